"""A user objective term: ask finger III to squeeze with about 1.5 N, on top of min |F|^2.

An objective term returns (H, g) over the physical vector y = (qdot, F, v_t, w_z) of
handplan.state.StepState: its value is 1/2 y'Hy + g'y.
"""

import numpy as np

from handplan.objectives import UserCost, preset
from handplan.paper import paper_planner


def finger3_normal_force(state):
    H = np.zeros((state.ny, state.ny))
    g = np.zeros(state.ny)
    i = state.normal_force_index(2)
    H[i, i] = 2.0          # (Fn - 1.5)^2 = Fn^2 - 3 Fn + const
    g[i] = -3.0
    return H, g


terms = preset("min-force") + [UserCost(finger3_normal_force, weight=10.0, name="fn3")]
planner = paper_planner(modes="rolling", objectives=terms)
result = planner.run(steps=50)
print("finger III normal force:", -np.einsum("ij,ij->i", result.contact_force[:, 2], result.object_normal[:-1, 2]))
