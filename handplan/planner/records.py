r"""What a planner run records: the step arrays and states (:class:`_Recorder`), and ``meta.stopped``
when a run stops early (a planning error, a signal, an internal error; ``docs/result-format.md``).

Shared by the planner's loop (:mod:`handplan.planner`) and the gait runner's (:mod:`handplan.gait.runner`,
which the planner hands these records).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from handplan.exceptions import HandplanError, InfeasibleStepError, PlanningError, SurfaceDomainError
from handplan.geometry.surfaces import Surface
from handplan.model.hand import Fingertip
from handplan.signals import describe, signal_name

#: ``meta.stopped.reason`` of the errors that carry no ``reason`` of their own.
_REASONS = {"SingularContactError": "singular-contact", "ContactLostError": "contact-lost",
            "ContactError": "contact-solve", "SurfaceDomainError": "surface-domain", "SurfaceError": "surface",
            "SolverError": "solver"}


def _stop_record(step: int, t: float, err: HandplanError) -> dict:
    """``meta.stopped`` for a planning error at ``step``: where, why, and the contact or groups involved."""
    msg = str(err)
    if not msg.startswith(f"step {step} "):
        msg = f"step {step} (t = {t:.4g} s): {msg}"
    reason = getattr(err, "reason", None) or _REASONS.get(type(err).__name__, type(err).__name__)
    stopped = {"step": step, "time": t, "reason": reason, "error": type(err).__name__, "message": msg}
    if isinstance(err, InfeasibleStepError):
        stopped["groups"] = err.groups
    for key in ("contact", "finger"):
        if getattr(err, key, None) is not None:
            stopped[key] = getattr(err, key)
    return stopped


def _interrupt_record(step: int, t: float, err: BaseException) -> dict:
    """``meta.stopped`` for a run stopped by a signal at ``step``: the signal's name and what it means."""
    name = signal_name(err)
    return {"step": step, "time": t, "reason": "interrupted", "signal": name, "error": type(err).__name__,
            "message": f"step {step} (t = {t:.4g} s): {describe(name)}"}


def _internal_record(step: int, t: float, err: BaseException) -> dict:
    """``meta.stopped`` for an internal error at ``step`` (a bug: the finished steps are kept, then it propagates)."""
    return {"step": step, "time": t, "reason": "internal-error", "error": type(err).__name__,
            "message": f"step {step} (t = {t:.4g} s): internal error: {type(err).__name__}: {err}"}


def _keep_finished(rec: _Recorder, srec: _Recorder) -> int:
    """Drop a partly recorded step (interrupted while recording): ``N`` step rows and ``N + 1`` states."""
    n = min(srec.counts.values(), default=0)
    n = min([n] + [c - 1 for c in rec.counts.values()])
    srec.truncate(n)
    rec.truncate(n + 1)
    return n


def _contact_step_error(step: int, t: float, i: int, tip: Fingertip, object_surface: Surface,
                        err: HandplanError) -> PlanningError:
    """The planning error of contact ``i`` whose update failed: the surface whose domain it left, or why."""
    if isinstance(err, SurfaceDomainError):
        name = getattr(err, "surface", "")
        if name == tip.surface.name != object_surface.name:
            which = "fingertip's"
        elif name == object_surface.name != tip.surface.name:
            which = "object's"
        else:
            u = getattr(err, "u", None)
            off_tip = u is not None and tip.surface.domain_violation(u, 1e-9) is not None
            which = "fingertip's" if off_tip else "object's"
        text = str(err)
        text = text[len(f"contact {i}: "):] if text.startswith(f"contact {i}: ") else text
        text = text.replace("; the contact has left the surface's chart", "")
        hint = ("the fingertip rolled to the edge of its surface: shorten the motion or start from a grasp nearer "
                "the middle of the fingertip" if which == "fingertip's" else
                "the contact reached the edge of the object's surface: change the grasp or the motion")
        out = PlanningError(f"step {step} (t = {t:.4g} s): contact {i} ({tip.name}) leaves the {which} surface "
                            f"({text}); {hint}", step=step, time=t, reason="surface-domain")
    else:
        text = str(err) if str(err).startswith(f"contact {i}") else f"contact {i} ({tip.name}): {err}"
        out = PlanningError(f"step {step} (t = {t:.4g} s): {text}", step=step, time=t,
                            reason=_REASONS.get(type(err).__name__, "contact-solve"))
    out.contact, out.finger = i, tip.name
    return out


#: Recorded arrays kept as integers, and as booleans (the others are float64).
_INT_KEYS = frozenset({"mode", "qp_count"})


_BOOL_KEYS = frozenset({"active"})


#: Rows preallocated at most (the steps a scenario may ask for, ``handplan.scenario.MAX_STEPS``); a longer
#: run of the Python API grows its buffers by doubling.
_MAX_PREALLOCATED = 1_000_000


class _Recorder:
    """Rows of named arrays, each preallocated for ``rows`` rows of its final dtype.

    Memory grows by the size of the saved data and no more (``docs/memory.md``): each array is one
    ``numpy.empty`` buffer whose pages the system maps as rows are written (a run stopped early holds the
    rows it wrote), there are no per-row Python objects, and :meth:`arrays` returns views of the buffers,
    with no copy (an earlier chunked recorder joined its chunks at the end, which doubled the peak: the
    freed chunks stayed in the process). Beyond ``rows`` rows a buffer doubles (not expected: the planner
    knows its rows).
    """

    def __init__(self, rows: int = 512) -> None:
        self.rows = max(1, int(rows))
        self._buffers: dict[str, np.ndarray] = {}
        self.counts: dict[str, int] = {}

    def add(self, **kw: Any) -> None:
        """Append one row to each named array (created on its first row, with that row's shape)."""
        for key, v in kw.items():
            buf = self._buffers.get(key)
            n = self.counts.get(key, 0)
            if buf is None:
                buf = self._buffers[key] = np.empty((self.rows, *np.shape(v)), dtype=np.int64 if key in _INT_KEYS
                                                    else np.bool_ if key in _BOOL_KEYS else np.float64)
            elif n == len(buf):
                grown = np.empty((2 * n, *buf.shape[1:]), dtype=buf.dtype)
                grown[:n] = buf
                buf = self._buffers[key] = grown
            buf[n] = v
            self.counts[key] = n + 1

    def truncate(self, n: int) -> None:
        """Keep the first ``n`` rows of every array."""
        for key, count in self.counts.items():
            self.counts[key] = min(count, n)

    def arrays(self) -> dict:
        """Each array's recorded rows (views of the buffers)."""
        return {key: buf[:self.counts[key]] for key, buf in self._buffers.items()}
