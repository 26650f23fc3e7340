r"""Contact modes as classes: one file a mode (:mod:`.base` explains what a mode provides).

An *assignment* is a tuple of mode codes, one per contact (ints, so that they hash and compare fast
and the compiled kernels take them): ``MODES[code]`` is the mode's object.

=============  ====  =================  ===============  ==========  ==========
mode           code  saved as           force            kinematic   internal
=============  ====  =================  ===============  ==========  ==========
``roll``       0     ``roll`` (0)       inscribed        no slip     no
``slide``      1     ``slide`` (1)      cone edge, ray   slip ``d``  no
``pure-roll``  2     ``pure-roll`` (2)  inscribed        no slip,    no
                                                         no spin
``relaxed``    3     ``slide`` (1)      circumscribed    free        yes
``unloaded``   4     ``slide`` (1)      none             free        yes
=============  ====  =================  ===============  ==========  ==========

Saved code 3, ``free``, is a released contact (finger gaiting): it is not in the step QP (no mode).
"""

from __future__ import annotations

from collections.abc import Iterable

from handplan.step.contact_modes.base import (
    F_IN,
    F_OUT,
    F_SLIDE,
    F_ZERO,
    K_FREE,
    K_PURE,
    K_ROLL,
    K_SLIDE,
    ContactMode,
    SavedMode,
    pyramid_edges,
)
from handplan.step.contact_modes.pure_roll import PURE_ROLL_MODE, PureRoll
from handplan.step.contact_modes.relaxed import RELAXED_MODE, Relaxed
from handplan.step.contact_modes.roll import ROLL_MODE, Roll
from handplan.step.contact_modes.slide import SLIDE_MODE, Slide
from handplan.step.contact_modes.unloaded import UNLOADED_MODE, Unloaded

#: Every mode of the step QP, indexed by its code.
MODES: tuple[ContactMode, ...] = (ROLL_MODE, SLIDE_MODE, PURE_ROLL_MODE, RELAXED_MODE, UNLOADED_MODE)
#: The codes, for assignments.
ROLL, SLIDE, PURE_ROLL, RELAXED, UNLOADED = (m.code for m in MODES)
#: Names of the saved modes (a plan's ``mode`` column indexes this list; ``meta.mode_names``).
MODE_NAMES: list[str] = [s.label for s in SavedMode]
#: Saved code of each mode code (``SAVED[code]``).
SAVED: tuple[int, ...] = tuple(int(m.saved) for m in MODES)
#: Codes of the sliding modes (loaded or not).
SLIDING: frozenset[int] = frozenset(m.code for m in MODES if m.sliding)


def _check_registry() -> None:
    """Each mode's code is its index in :data:`MODES` (a new mode file registered in the wrong place fails
    at import, not in a plan)."""
    for i, m in enumerate(MODES):
        if m.code != i:
            raise RuntimeError(f"contact mode {m.name!r} has code {m.code} but sits at MODES[{i}]")


_check_registry()


def saved_modes(modes: Iterable[int]) -> tuple:
    """The saved mode codes of an assignment (``relaxed`` and ``unloaded`` are saved as ``slide``)."""
    return tuple(SAVED[m] for m in modes)


__all__ = [
    "F_IN", "F_OUT", "F_SLIDE", "F_ZERO", "K_FREE", "K_PURE", "K_ROLL", "K_SLIDE", "MODES", "MODE_NAMES",
    "PURE_ROLL", "PURE_ROLL_MODE", "RELAXED", "RELAXED_MODE", "ROLL", "ROLL_MODE", "SAVED", "SLIDE", "SLIDE_MODE",
    "SLIDING", "UNLOADED", "UNLOADED_MODE", "ContactMode", "PureRoll", "Relaxed", "Roll", "SavedMode", "Slide",
    "Unloaded", "pyramid_edges", "saved_modes",
]
