"""The Allegro hand (four fingers, 16 joints) turning a sphere, from the shipped example scenario.

    python examples/allegro.py [STEPS]      # default: the scenario's whole motion

Needs the hands extra (the Allegro URDF from example-robot-data): pip install "handplan[hands]".
"""

import sys
from pathlib import Path

import numpy as np

import handplan

steps = int(sys.argv[1]) if len(sys.argv) > 1 else None

scenario = handplan.Scenario.load(Path(__file__).with_name("allegro_sphere.toml"))
print(f"hand {scenario.hand.name}, a {scenario.object.shape} of radius {scenario.object.radius} m, "
      f"mu = {scenario.contact.mu}")
result = handplan.plan(scenario, steps=steps, out="allegro.npz")
normal = -np.einsum("ikj,ikj->ik", result.contact_force, result.object_normal[:-1])
for name, fn in zip(result.finger_names, normal.T):
    print(f"{name}: normal force {fn.min():.3f} to {fn.max():.3f} N")
print(result.summary())
