"""How the minimum-joint-velocity plan changes with the friction coefficient: a sweep in a Python loop.

    python examples/friction_sweep.py [STEPS]      # default 100 steps per case

For many cases, handplan sweep runs them in parallel on Dask (examples/dask_sweep.py, docs/sweeps.md).
"""

import sys

import numpy as np

import handplan

steps = int(sys.argv[1]) if len(sys.argv) > 1 else 100

for mu in (0.2, 0.5, 1.0):
    r = handplan.plan(steps=steps, overrides={"contact.mu": mu, "planner.objective": "min-joint-velocity",
                                              "planner.modes": "general"})
    sliding = float(np.mean(r.mode == r.mode_names.index("slide")))
    print(f"mu = {mu:.2f}: sum |qdot|^2 dt = {np.sum(r.qdot ** 2) * r.dt:.4g}, sliding {100 * sliding:.0f}%")
