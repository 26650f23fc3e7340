"""Export a plan: a CSV table (no pandas needed), a pandas DataFrame, the JSON summary, and its scenario
as a TOML file that plans it again.

    python examples/export.py [STEPS]      # default 50 steps
"""

import json
import sys

import handplan

steps = int(sys.argv[1]) if len(sys.argv) > 1 else 50

scenario = handplan.Scenario.load()          # the paper's task
scenario.planner.objective = "min-force"
scenario.planner.steps = steps
scenario.save("min-force.toml")              # handplan run min-force.toml plans the same
result = handplan.plan("min-force.toml")

result.to_csv("min-force.csv")               # one row per state; step columns NaN on the last row
with open("min-force.json", "w") as f:
    json.dump(result.summary_dict(), f, indent=2)
try:
    df = result.to_dataframe()               # pandas is optional: pip install "handplan[pandas]"
    print(df[["q.finger1_joint1", "contact_force.finger III.z"]].describe())
except handplan.MissingExtraError as err:
    print(err)
print("wrote min-force.toml, min-force.csv, min-force.json")
