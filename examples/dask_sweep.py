"""A sweep on Dask from Python: three friction coefficients on a local cluster, then the table.

    python examples/dask_sweep.py [STEPS]      # default 100 steps per case

Needs the sweep extra: pip install "handplan[sweep]". The same from the command line:
handplan sweep examples/sweep_mu.toml -o sweep_mu/ (docs/sweeps.md).
"""

import csv
import sys
from pathlib import Path

from handplan.sweep import run_sweep

SWEEP = """
[set]
"planner.steps" = {steps}
"planner.objective" = "min-joint-velocity"

[grid]
"contact.mu" = [0.2, 0.5, 1.0]
"""


def main(steps: int) -> None:
    sweep_file = Path("friction.sweep.toml")
    sweep_file.write_text(SWEEP.format(steps=steps))
    table = run_sweep(sweep_file, "friction-sweep", n_workers=2)
    with open(table, newline="") as f:
        for row in csv.DictReader(f):
            print(f"mu = {row['contact.mu']}: {row['status']}, {row['steps']} steps, "
                  f"sum |qdot|^2 dt = {row['qdot_sq_dt']}")
    print(f"table: {table}")


if __name__ == "__main__":  # Dask's worker processes may import this file again: run the sweep only here
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 100)
