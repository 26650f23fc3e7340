"""The colours of the contact modes: the one palette the figures (:mod:`handplan.plots`) and the 3-D
viewer (:mod:`handplan.viewer`) share.

Colours are hex strings (matplotlib's form); :func:`rgb` gives the viewer's RGB in [0, 1].
"""

from __future__ import annotations

#: Colour of each contact mode (``meta.mode_names``), by mode name: roll blue (darker than the viewer's teal
#: object and its light background, opposite the slide yellow and the fingertips' orange: a roll marker's edge
#: blended with an orange tip is grey, not yellow), slide yellow, pure-roll dark grey, free (a released
#: contact, finger gaiting) a light grey that the figures hatch and the viewer never draws (no marker).
MODE_COLOURS = {"roll": "#2166AC", "slide": "#F0E442", "pure-roll": "#505050", "free": "#D9D9D9"}
#: Colour of a mode without an entry in :data:`MODE_COLOURS`.
OTHER_MODE_COLOUR = "#FF00FF"
#: Colour of the hatch of the free mode's bars in the figures' mode timelines.
FREE_HATCH_COLOUR = "#8C8C8C"


def mode_colour(name: str) -> str:
    """The colour of mode ``name`` as ``#RRGGBB`` (:data:`OTHER_MODE_COLOUR` for an unknown mode)."""
    return MODE_COLOURS.get(name, OTHER_MODE_COLOUR)


def rgb(colour: str) -> tuple[float, float, float]:
    """A ``#RRGGBB`` colour as RGB in [0, 1]."""
    h = colour.lstrip("#")
    if len(h) != 6:
        raise ValueError(f"not a #RRGGBB colour: {colour!r}")
    r, g, b = (int(h[i:i + 2], 16) / 255.0 for i in (0, 2, 4))
    return r, g, b


def mode_rgb(name: str) -> tuple[float, float, float]:
    """The colour of mode ``name`` as RGB in [0, 1] (:data:`OTHER_MODE_COLOUR` for an unknown mode)."""
    return rgb(mode_colour(name))


__all__ = ["FREE_HATCH_COLOUR", "MODE_COLOURS", "OTHER_MODE_COLOUR", "mode_colour", "mode_rgb", "rgb"]
