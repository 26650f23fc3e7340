"""The ``handplan`` command with hooks for the signal tests (``tests/test_signals.py``).

``python tests/_signal_driver.py ARGS...`` runs ``handplan ARGS...`` and prints ``STEP n`` on stdout after
each planned step. ``HANDPLAN_TEST_HOLD`` = ``load`` (reading the scenario), ``save`` (the planner about to
write its result) or ``write`` (the result's ``.part`` file open, before its bytes) makes the process print
``HOLD <point>`` there and wait for a line on stdin, so a test can send a signal at that point.
"""

from __future__ import annotations

import os
import sys


def _hold(point: str) -> None:
    if os.environ.get("HANDPLAN_TEST_HOLD") == point:
        print(f"HOLD {point}", flush=True)
        sys.stdin.readline()


def _install() -> None:
    import handplan.planner as planner
    import handplan.results as results
    import handplan.scenario as scenario

    run = planner.Planner.run

    def run_printing(self, *args, progress=None, **kw):
        def tell(done, total):
            if progress is not None:
                progress(done, total)
            print(f"STEP {done}", flush=True)

        return run(self, *args, progress=tell, **kw)

    planner.Planner.run = run_printing
    load = scenario.load_scenario

    def load_holding(*args, **kw):
        _hold("load")
        return load(*args, **kw)

    scenario.load_scenario = load_holding
    write = planner.write_result

    def write_holding(*args, **kw):
        _hold("save")
        return write(*args, **kw)

    planner.write_result = write_holding
    savez = results.np.savez

    def savez_holding(*args, **kw):
        _hold("write")
        return savez(*args, **kw)

    results.np.savez = savez_holding


if __name__ == "__main__":
    _install()
    from handplan.cli import main

    sys.exit(main(sys.argv[1:]))
