"""Regenerate docs/scenarios.md from handplan.scenario.SCHEMA."""

from pathlib import Path

from handplan.scenario import REQUIRED, SCHEMA

HEADER = """# Scenario files

A scenario is a TOML file with the sections below. Every field is optional unless marked required;
defaults are filled in and the resolved scenario is saved in each plan's `meta.scenario`. Unknown
sections or keys are errors (the nearest valid name is suggested). Any field can be overridden on the
command line: `handplan run SCENARIO --set section.field=VALUE` (VALUE in TOML syntax).

The paper's task, `handplan/scenario/data/paper.toml`, is the default scenario.

This page is generated from `handplan.scenario.SCHEMA` (`python docs/gen_scenarios.py`); a test checks
that it is up to date.
"""


def render() -> str:
    lines = [HEADER]
    for sec, fields in SCHEMA.items():
        lines += [f"## `[{sec}]`", "", "| field | default | meaning |", "|---|---|---|"]
        for k, (_kind, default, doc) in fields.items():
            d = "**required**" if default is REQUIRED else ("—" if default is None else f"`{default}`")
            text = doc.replace("|", "\\|")
            lines.append(f"| `{k}` | {d} | {text} |")
        lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    Path(__file__).with_name("scenarios.md").write_text(render())
