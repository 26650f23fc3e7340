"""A user objective term: ask finger III to squeeze with about 1.5 N, on top of min |F|^2.

    python examples/custom_objective.py [STEPS]      # default 50 steps

An objective term returns (H, g) over the physical vector y = (qdot, F, v_t, w_z) of
handplan.step.state.StepState: its value is 1/2 y'Hy + g'y. A user term is a Python function, so it goes to
the planner directly (a scenario file names built-in terms only, planner.weights).
"""

import sys

import numpy as np

from handplan.paper import paper_planner
from handplan.step.objectives import UserCost, preset

steps = int(sys.argv[1]) if len(sys.argv) > 1 else 50


def finger3_normal_force(state):
    H = np.zeros((state.ny, state.ny))
    g = np.zeros(state.ny)
    i = state.normal_force_index(2)
    H[i, i] = 2.0          # (Fn - 1.5)^2 = Fn^2 - 3 Fn + const
    g[i] = -3.0
    return H, g


terms = preset("min-force") + [UserCost(finger3_normal_force, weight=10.0, name="fn3")]
planner = paper_planner(modes="rolling", objectives=terms)
result = planner.run(steps=steps)
normal = -np.einsum("ij,ij->i", result.contact_force[:, 2], result.object_normal[:-1, 2])
print(f"finger III normal force over {result.n_steps} steps: {normal.min():.3f} to {normal.max():.3f} N")
