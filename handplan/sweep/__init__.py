"""Parameter sweeps: many variants of one scenario, planned in parallel on Dask (``docs/sweeps.md``).

A sweep file is TOML::

    base = "my_scenario.toml"          # relative to the sweep file; default: the paper's task
    [set]                              # overrides shared by every case (optional)
    "planner.steps" = 100
    [grid]                             # Cartesian product of these values (optional)
    "contact.mu" = [0.2, 0.5, 1.0]
    [[cases]]                          # explicit cases (optional); each one runs at every grid point
    "planner.objective" = "min-force"

Keys are the dotted scenario fields of ``docs/scenarios.md``, quoted (``"contact.mu"``) or as TOML dotted
keys (``contact.mu``). A case's overrides are ``[set]``, then the case's own, then its grid point. A top-level
``worker_timeout = 60`` sets how long [s] the sweep waits while no Dask worker is alive before it stops.
The file is read like a scenario file (:func:`handplan.scenario.read_toml`: size and nesting limited).

Each case is one Dask task (``dask.distributed``): the client resolves the scenario, a worker builds the
planner and plans, and the client writes ``cases/<case-id>.npz`` (the ``handplan-result/1`` file, also when
the run stopped early; ``meta.sweep`` records the case) or, when the case could not be planned at all
(bad input), ``cases/<case-id>.json``. Workers need handplan installed but no shared file system.
A rerun skips every case whose file exists, is readable and was made from the same resolved scenario.
When the cluster has had no live worker for ``worker_timeout`` seconds, the sweep stops
(:class:`NoWorkerError`): the finished cases stay in ``cases/``, the table marks the others ``not-run``.
The table ``sweep.csv`` (and ``sweep.parquet`` when pyarrow is installed) has one row per case, and
``sweep_<key>.png`` plots the main figures against each swept key.

The modules: :mod:`~handplan.sweep.spec` (the sweep file), :mod:`~handplan.sweep.case` (one case: its job,
its file, its row), :mod:`~handplan.sweep.run` (the run on Dask), :mod:`~handplan.sweep.table` (the table and
the plots), :mod:`~handplan.sweep.command` (``handplan sweep``).
"""

from __future__ import annotations

from handplan.sweep.case import LEAD_COLUMNS, METRIC_COLUMNS, STATUSES
from handplan.sweep.case import _done_row as _done_row
from handplan.sweep.case import _run_case as _run_case
from handplan.sweep.command import add_sweep_parser, cmd_sweep
from handplan.sweep.run import run_sweep
from handplan.sweep.spec import (
                                 DEFAULT_WORKER_TIMEOUT,
                                 MAX_WORKER_TIMEOUT,
                                 SWEEP_KEYS,
                                 NoWorkerError,
                                 Sweep,
                                 SweepCase,
                                 SweepError,
                                 case_id,
                                 check_worker_timeout,
                                 load_sweep,
)
from handplan.sweep.table import MIN_RELATIVE_SPAN, PLOTTED, plot_sweep, sweep_figure

__all__ = ["DEFAULT_WORKER_TIMEOUT", "LEAD_COLUMNS", "MAX_WORKER_TIMEOUT", "METRIC_COLUMNS", "MIN_RELATIVE_SPAN",
           "PLOTTED", "STATUSES", "SWEEP_KEYS", "NoWorkerError", "Sweep", "SweepCase", "SweepError", "add_sweep_parser",
           "case_id", "check_worker_timeout", "cmd_sweep", "load_sweep", "plot_sweep", "run_sweep", "sweep_figure"]
