"""Which page documents which modules (read by conf.py and tests/test_docs_build.py; no Sphinx needed).

Each page lists its modules with an ``.. automodule::`` in the order a reader takes them. A public module of
a page's package that the page does not list yet (a module added since) is appended to that page when
the pages are built, so a new module is documented, and its docstrings checked, from its first commit;
list it on the page where it belongs to put it in its place.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
API = Path(__file__).resolve().parent

#: The packages each page documents (the page's own modules are in its .rst).
PAGE_PACKAGES = {
    "geometry": ("handplan.geometry",),
    "model": ("handplan.model",),
    "step": ("handplan.step",),
    "gait": ("handplan.gait",),
    "planner": ("handplan.planner",),
    "results": ("handplan.results",),
    "scenario": ("handplan.scenario",),
    "simulation": ("handplan.simulation",),
    "viewer": ("handplan.viewer",),
    "plots": ("handplan.plots",),
    "reproduce": ("handplan.reproduce",),
    "sweep": ("handplan.sweep",),
    "cli": ("handplan.cli",),
}

AUTOMODULE = re.compile(r"^\.\. automodule:: (\S+)", re.M)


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


def listed(text: str) -> list[str]:
    """The modules a page's text lists."""
    return AUTOMODULE.findall(text)


def unlisted(page: str, text: str) -> list[str]:
    """The public modules of the page's packages that its text does not list, sorted."""
    packages = PAGE_PACKAGES.get(page, ())
    have = set(listed(text))
    return sorted(m for m in public_modules() if m not in have
                  and any(m == p or m.startswith(p + ".") for p in packages))


def appended(page: str, text: str) -> str:
    """The page's text with its unlisted modules appended, each under its own heading."""
    for module in unlisted(page, text):
        title = f"``{module}``"
        text += f"\n{title}\n{'-' * len(title)}\n\n.. automodule:: {module}\n"
    return text


def documented() -> set[str]:
    """Every module the pages document, listed or appended."""
    return {m for page in API.glob("*.rst") for m in listed(appended(page.stem, page.read_text()))}
