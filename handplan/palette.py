"""The colours of the contact modes: the one palette the figures (:mod:`handplan.plots`) and the 3-D
viewer (:mod:`handplan.viewer`) share.

Colours are hex strings (matplotlib's form); :func:`rgb` gives the viewer's RGB in [0, 1].
"""

from __future__ import annotations

#: Colour of each contact mode (``meta.mode_names``), by mode name.
MODE_COLOURS = {"roll": "#B0B0B0", "slide": "#F0E442", "pure-roll": "#505050"}
#: Colour of a mode without an entry in :data:`MODE_COLOURS`.
OTHER_MODE_COLOUR = "#FF00FF"


def rgb(colour: str) -> tuple[float, float, float]:
    """A ``#RRGGBB`` colour as RGB in [0, 1]."""
    h = colour.lstrip("#")
    if len(h) != 6:
        raise ValueError(f"not a #RRGGBB colour: {colour!r}")
    return tuple(int(h[i:i + 2], 16) / 255.0 for i in (0, 2, 4))


def mode_rgb(name: str) -> tuple[float, float, float]:
    """The colour of mode ``name`` as RGB in [0, 1] (:data:`OTHER_MODE_COLOUR` for an unknown mode)."""
    return rgb(MODE_COLOURS.get(name, OTHER_MODE_COLOUR))


__all__ = ["MODE_COLOURS", "OTHER_MODE_COLOUR", "mode_rgb", "rgb"]
