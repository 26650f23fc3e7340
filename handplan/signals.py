"""Stop signals: SIGINT (Ctrl-C), SIGTERM and SIGHUP end a command the same way.

Inside :func:`stop_signals` (the ``handplan`` command runs every subcommand in it) each of the three
raises :class:`Interrupted`, a :class:`KeyboardInterrupt` that names the signal, so the code that keeps
the finished steps on Ctrl-C keeps them on ``kill`` or a closed terminal too. Only the first signal
raises: later ones are noted and dropped, so a second Ctrl-C while the finished steps are being saved
cannot drop them. :func:`deferred` holds the signals back over a save that must complete (also with
Python's default handlers, for :meth:`handplan.planner.Planner.run` called from Python) and delivers the
first one afterwards.

A signal that the process ignores when it starts (``nohup`` ignores SIGHUP) stays ignored.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

#: The signals that stop a command, and the exit code of each (128 + the signal's number).
STOP_SIGNALS: tuple[signal.Signals, ...] = tuple(
    s for s in (getattr(signal, name, None) for name in ("SIGINT", "SIGTERM", "SIGHUP")) if s is not None)
EXIT_CODES: dict[str, int] = {s.name: 128 + int(s) for s in STOP_SIGNALS}


class Interrupted(KeyboardInterrupt):
    """A stop signal arrived (a :class:`KeyboardInterrupt`, so ``except KeyboardInterrupt`` catches it).

    Attributes:
        signum: The signal's number.
        name: Its name (``"SIGINT"``, ``"SIGTERM"``, ``"SIGHUP"``).
        exit_code: ``128 + signum``: 130, 143, 129.
        result: The partial :class:`handplan.results.Result` saved before the interrupt reached the
            caller, when there is one (set by the planner).
    """

    def __init__(self, signum: int) -> None:
        self.signum = int(signum)
        self.name = signal.Signals(self.signum).name
        self.exit_code = 128 + self.signum
        self.result = None
        super().__init__(describe(self.name))


def interrupt_in(err: BaseException) -> KeyboardInterrupt | None:
    """The interruption (Ctrl-C, a stop signal) behind ``err``, or ``None``: a signal that arrives while a
    compiled function runs (a Numba kernel) raises its ``KeyboardInterrupt`` there, and the call returns as a
    ``SystemError`` ("returned a result with an exception set") chained to it."""
    seen = set()
    e: BaseException | None = err
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return e
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return None


def describe(name: str) -> str:
    """The words for a stop signal: ``"interrupted by the user (Ctrl-C, SIGINT)"``, ``"stopped by SIGTERM"``."""
    if name == "SIGINT":
        return "interrupted by the user (Ctrl-C, SIGINT)"
    if name == "SIGHUP":
        return "stopped by SIGHUP (the terminal closed)"
    return f"stopped by {name}"


def signal_name(err: BaseException) -> str:
    """The stop signal behind a :class:`KeyboardInterrupt` (a plain one is Ctrl-C: ``"SIGINT"``)."""
    return getattr(err, "name", "SIGINT")


def exit_code(err: BaseException) -> int:
    """The exit code for an interrupt: 130 (SIGINT), 143 (SIGTERM), 129 (SIGHUP)."""
    return int(getattr(err, "exit_code", EXIT_CODES["SIGINT"]))


class _State:
    """What the handler has done: the signal it raised, and the ones it noted since."""

    def __init__(self) -> None:
        self.raised: int | None = None
        self.noted: list[int] = []
        self.holding = 0

    def reset(self) -> None:
        self.raised, self.noted, self.holding = None, [], 0


_STATE = _State()


def _handler(signum: int, frame: FrameType | None) -> None:  # noqa: ARG001 - the signal module's signature
    if _STATE.raised is not None or _STATE.holding:
        _STATE.noted.append(signum)
        return
    _STATE.raised = signum
    raise Interrupted(signum)


def _noting_handler(signum: int, frame: FrameType | None) -> None:  # noqa: ARG001
    _STATE.noted.append(signum)


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextmanager
def stop_signals() -> Iterator[None]:
    """Within this block SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted` (the first one only).

    Outside the main thread (where Python cannot set handlers) it does nothing. The previous handlers
    are restored on exit.
    """
    if not _main_thread():
        yield
        return
    previous = {}
    for s in STOP_SIGNALS:
        old = signal.getsignal(s)
        if old is signal.SIG_IGN:  # ignored by whoever started us (nohup): keep it so
            continue
        previous[s] = old
        signal.signal(s, _handler)
    _STATE.reset()
    try:
        yield
    finally:
        for s, old in previous.items():
            signal.signal(s, old)
        _STATE.reset()


@contextmanager
def deferred(deliver: bool = True) -> Iterator[list[int]]:
    """Hold the stop signals back over a block that must complete (writing a result file).

    A signal arriving inside is noted (the yielded list gets its number). On exit the handlers are
    restored and, when ``deliver`` is true, the first noted signal is sent again, so it takes effect
    after the block (through :func:`stop_signals`' handler, or Python's default); with
    ``deliver=False`` (the run is already stopping on a signal) noted signals are dropped.
    """
    if not _main_thread():
        yield []
        return
    start = len(_STATE.noted)
    ours = {s for s in STOP_SIGNALS if signal.getsignal(s) is _handler}
    previous = {}
    for s in STOP_SIGNALS:
        if s in ours:
            continue
        old = signal.getsignal(s)
        if old is signal.SIG_IGN or old is None:
            continue
        previous[s] = old
        signal.signal(s, _noting_handler)
    _STATE.holding += 1
    arrived: list[int] = []
    try:
        yield arrived
    finally:
        _STATE.holding -= 1
        for s, old in previous.items():
            signal.signal(s, old)
        arrived.extend(_STATE.noted[start:])
        del _STATE.noted[start:]
        if deliver and arrived and _STATE.raised is None:
            signal.raise_signal(arrived[0])


__all__ = ["EXIT_CODES", "Interrupted", "STOP_SIGNALS", "deferred", "describe", "exit_code", "signal_name",
           "stop_signals"]
