"""Plan the paper's task from Python and print what the plan decided."""

import numpy as np

from handplan.results import read_result
from handplan.scenario import build_planner, load_scenario

scenario, _ = load_scenario(overrides={"planner.objective": "min-force", "planner.modes": "general"})
planner = build_planner(scenario)
result = planner.run(out="paper-min-force.npz")

saved = read_result("paper-min-force.npz")
print(f"{saved.n_steps} steps, max |gap| {np.abs(saved.gap).max():.2e} m")
print("finger III's share of the vertical force:",
      float(saved.contact_force[:, 2, 2].sum() / saved.contact_force[:, :, 2].sum()))
