"""The API documentation (docs/api): every public module has its page, and Sphinx builds it without a warning."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
API = ROOT / "docs" / "api"


# docs/api/pages.py: which page documents which modules (loaded by path: docs/ is no package)
_spec = importlib.util.spec_from_file_location("handplan_docs_pages", API / "pages.py")
pages = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(pages)


def test_every_public_module_is_on_a_page():
    missing = sorted(pages.public_modules() - pages.documented())
    assert not missing, (f"public modules on no page of docs/api: {missing}; add an '.. automodule::' for each "
                         "to its layer's page, or the new package to pages.PAGE_PACKAGES (docs/api/README.md)")


def test_no_page_names_a_module_that_is_gone():
    gone = sorted(pages.documented() - pages.public_modules())
    assert not gone, f"docs/api documents modules that do not exist (or are private): {gone}"


def test_a_module_a_page_does_not_list_is_appended_to_it():
    text = (API / "step.rst").read_text()
    assert "handplan.step.state" in pages.listed(text)
    without = text.replace(".. automodule:: handplan.step.state\n", "")
    assert pages.unlisted("step", without) == ["handplan.step.state"]
    assert pages.listed(pages.appended("step", without))[-1] == "handplan.step.state"


@pytest.mark.slow
def test_sphinx_builds_without_warnings(tmp_path):
    pytest.importorskip("sphinx", reason='the docs extra: pip install ".[docs]"')
    run = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(API),
                          str(tmp_path / "html")], cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-4000:]
    assert (tmp_path / "html" / "step.html").is_file()
