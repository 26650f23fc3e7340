"""Progress bars with an ETA (tqdm) for planning runs, the paper's reproduction and sweeps.

Bars go to stderr, so a command's stdout (its summary, ``--json``) stays clean. They are drawn only when
asked (``enabled``); the command line asks on a terminal unless ``-q``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import IO, Any, Literal

#: Called once per process, with a kernel's name, when the step core's compiled kernels are not in Numba's
#: on-disk cache and are about to be compiled (the first plan after an install: about 25 s of CPU;
#: :mod:`handplan.step._kernels`). ``None``: logged at INFO on the ``handplan`` logger. The ``handplan`` command
#: sets it to print one line on a terminal.
on_compile: Callable[[str], object] | None = None


class Bar:
    """A tqdm bar driven by ``bar(done, total)`` calls (the planner's ``progress`` callback).

    Args:
        desc: The bar's label, e.g. ``"planning"``.
        unit: What is counted (``"step"``, ``"case"``, ``"figure"``).
        enabled: ``False``: a bar that does nothing.
        initial: Units already done before the first call (sweep cases done by an earlier run).
    """

    def __init__(self, desc: str = "planning", unit: str = "step", enabled: bool = True, total: int | None = None,
                 initial: int = 0, file: IO[str] | None = None, leave: bool = True) -> None:
        self.enabled = enabled
        self._bar: Any = None  # the tqdm bar while open (tqdm is untyped)
        self._kw: dict[str, Any] = {"desc": desc, "unit": unit, "total": total, "initial": initial,
                                    "file": file or sys.stderr, "leave": leave, "mininterval": 0.2}
        if enabled and total is not None:
            self._open(total)

    def _open(self, total: int | None) -> None:
        import shutil

        from tqdm import tqdm

        self._kw["total"] = total
        # a terminal that reports no size (a bare pty: 0 x 0) would hide the bar: 100 x 20 then
        size = shutil.get_terminal_size((100, 20))
        self._bar = tqdm(ncols=min(size.columns or 100, 120), nrows=size.lines or 20, **self._kw)

    def __call__(self, done: int, total: int | None = None, postfix: str | None = None) -> None:
        if not self.enabled:
            return
        if self._bar is None:
            self._open(total)
        elif total is not None and total != self._bar.total:
            self._bar.total = total
            self._bar.refresh()
        if postfix is not None:
            self._bar.set_postfix_str(postfix, refresh=False)
        self._bar.update(done - self._bar.n)
        if self._bar.total is not None and done >= self._bar.total:
            self.close()

    def start(self, total: int, initial: int = 0) -> None:
        """Open the bar at ``initial`` of ``total`` (units done before, e.g. by an earlier run)."""
        if self.enabled and self._bar is None and initial < total:
            self._kw["initial"] = initial
            self._open(total)

    def write(self, text: str) -> None:
        """Print a line above the bar (or on stderr when there is none)."""
        if self._bar is not None:
            self._bar.write(text, file=self._kw["file"])
        elif self.enabled:
            self._kw["file"].write(text + "\n")
            self._kw["file"].flush()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Bar:
        return self

    def __exit__(self, *exc: object) -> Literal[False]:
        self.close()
        return False
