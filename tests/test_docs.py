"""The docs that are generated from the code are up to date, and the README's commands are the CI's."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_scenarios_doc_is_generated_from_schema():
    import importlib.util

    spec = importlib.util.spec_from_file_location("gen_scenarios", ROOT / "docs" / "gen_scenarios.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert (ROOT / "docs" / "scenarios.md").read_text() == mod.render(), "run python docs/gen_scenarios.py"


def test_readme_quick_start_has_two_commands_and_ci_runs_the_second():
    text = (ROOT / "README.md").read_text()
    block = text.split("## Quick start", 1)[1].split("```", 2)[1]
    commands = [line for line in block.strip().splitlines() if line.strip()]
    assert len(commands) == 2
    assert "handplan run" in commands[0]
    assert "pytest" in commands[1]
    ci = (ROOT / ".ci" / "run").read_text()
    assert "sed -n 2p" in ci and "README.md" in ci
