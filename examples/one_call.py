"""One call from Python: plan the paper's task, save it, read the plan back.

    python examples/one_call.py [STEPS]      # default: the whole motion (200 steps, 1 s)
"""

import sys

import numpy as np

import handplan

steps = int(sys.argv[1]) if len(sys.argv) > 1 else None

result = handplan.plan(steps=steps, out="paper-min-force.npz", progress=True,
                       overrides={"planner.objective": "min-force", "planner.modes": "general"})
print(result)                # Result(200 steps, 3 contacts, 12 joints, ...)
print(result.summary())

saved = handplan.read_result("paper-min-force.npz")
print(f"{saved.n_steps} steps, max |gap| {np.abs(saved.gap).max():.2e} m")
print("finger III's share of the vertical force:",
      float(saved.contact_force[:, 2, 2].sum() / saved.contact_force[:, :, 2].sum()))
