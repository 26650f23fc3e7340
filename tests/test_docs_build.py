"""The API documentation (docs/api): every public module has its page, and Sphinx builds it without a warning."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
API = ROOT / "docs" / "api"


def public_modules() -> set[str]:
    """Every module of handplan whose dotted name has no part starting with ``_`` (``__init__`` is its package)."""
    names = set()
    for path in (ROOT / "handplan").rglob("*.py"):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        if parts[-1] == "__main__" or any(p.startswith("_") for p in parts):
            continue
        names.add(".".join(parts))
    return names


def documented_modules() -> set[str]:
    return {m for page in API.glob("*.rst") for m in re.findall(r"^\.\. automodule:: (\S+)", page.read_text(), re.M)}


def test_every_public_module_has_an_automodule():
    missing = sorted(public_modules() - documented_modules())
    assert not missing, (f"public modules without a page in docs/api: {missing}; add an "
                         "'.. automodule::' for each to its layer's page (docs/api/README.md)")


def test_no_page_names_a_module_that_is_gone():
    gone = sorted(documented_modules() - public_modules())
    assert not gone, f"docs/api documents modules that do not exist (or are private): {gone}"


@pytest.mark.slow
def test_sphinx_builds_without_warnings(tmp_path):
    pytest.importorskip("sphinx", reason='the docs extra: pip install ".[docs]"')
    run = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(API),
                          str(tmp_path / "html")], cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-4000:]
    assert (tmp_path / "html" / "step.html").is_file()
