"""How the minimum-joint-velocity plan changes with the friction coefficient."""

import numpy as np

from handplan.paper import paper_planner

for mu in (0.2, 0.5, 1.0):
    r = paper_planner("min-joint-velocity", "general", mu=mu).run(steps=100)
    sliding = float(np.mean(r.mode == 1))
    print(f"mu = {mu:.2f}: sum |qdot|^2 dt = {np.sum(r.qdot ** 2) * r.meta['dt']:.4f}, sliding {100 * sliding:.0f}%")
