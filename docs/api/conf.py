"""Sphinx configuration of handplan's API documentation (built from the docstrings).

Build from the repository's root (the docs extra: ``pip install ".[docs]"``)::

    python -m sphinx -W --keep-going -b html docs/api docs/_build/api

Every object is documented at the module that defines it: re-exports (``handplan.Result``,
``handplan.scenario.resolve``, ...) are not documented a second time (``ignore-module-all`` below makes
autodoc list a module's own definitions only, whatever its ``__all__`` re-exports).
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))  # the checkout's handplan, installed or not
sys.path.insert(0, str(Path(__file__).resolve().parent))  # pages.py

import pages  # noqa: E402
from sphinx.ext.napoleon.docstring import GoogleDocstring  # noqa: E402
from sphinx.util import inspect as sphinx_inspect  # noqa: E402

import handplan  # noqa: E402

project = "handplan"
author = "the handplan authors"
copyright = "the handplan authors, Apache-2.0"  # noqa: A001
version = release = handplan.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
]

# Google-style docstrings (Args:, Returns:, Raises:, Attributes:). Args and Attributes are rendered by
# napoleon as one list each ("name (type) -- text"), not as :param:/:ivar: fields: the docstrings name
# several arguments on one line ("a, B: ..."), which those fields would split into a type and a name;
# and a dataclass's fields listed under Attributes are not described a second time as attributes.
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_param = False
napoleon_use_ivar = False
napoleon_custom_sections = [("Attributes", "params_style")]
napoleon_use_rtype = False

autodoc_default_options = {
    "members": True,
    "show-inheritance": True,
    "member-order": "bysource",
    "ignore-module-all": True,
}
autodoc_typehints = "signature"
# Signatures say ArrayLike (and the contact solve's Guess), not the unions they spell out to.
autodoc_type_aliases = {"ArrayLike": "ArrayLike", "Guess": "Guess"}
autodoc_preserve_defaults = True
autodoc_class_signature = "mixed"
# Every extra is installed by the docs extra (it includes the test extra's packages), so nothing is mocked
# except what only a user's machine has: example-robot-data (the hands extra) is imported lazily anyway.
autodoc_mock_imports: list[str] = []

# A docstring's ``code`` is code; single backticks too (the docstrings' habit from Markdown).
default_role = "code"

# MathJax: served from its CDN when the pages are read in a browser; the build fetches nothing.
html_theme = "alabaster"
html_theme_options = {"description": "quasistatic motion/force planning for multifingered hands", "fixed_sidebar": True}
html_static_path: list[str] = []
templates_path: list[str] = []
exclude_patterns = ["_build", "README.md", "pages.py"]
root_doc = "index"


def _skip_namedtuple_fields(app, what, name, obj, skip, options):
    """A NamedTuple's fields are listed under the class's Attributes: not again as "Alias for field number i"."""
    doc = getattr(obj, "__doc__", None) or ""
    if what == "class" and isinstance(doc, str) and doc.startswith("Alias for field number"):
        return True
    return None


def _text_only(self):
    """Napoleon reads a data, attribute or property docstring's first line as ``type: text``, but here that
    line is prose ("Ranges of the scalar fields, in their units: ``field: ...``"), so the whole docstring is
    read as text (the type, when annotated, comes from the annotation)."""
    return "", self.__class__(self._dedent(self._consume_to_end()), self._config).lines()


GoogleDocstring._consume_inline_attribute = _text_only

# Sphinx 9.0 shows an alias of autodoc_type_aliases inside a union by its repr
# ("TypeAliasForwardRef('ArrayLike') | None"); the signature should say its name.
if hasattr(sphinx_inspect, "TypeAliasForwardRef"):
    sphinx_inspect.TypeAliasForwardRef.__repr__ = lambda self: self.name


def _lookup(dotted: str):
    """The object a dotted name names (a module, or attributes of one), or ``None``."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except Exception:  # not a module (or one that cannot be imported): try a shorter prefix
            continue
        try:
            for attr in parts[i:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return None
        return obj
    return None


def _reexported_reference(app, env, node, contnode):
    """A reference to a re-exported name (``handplan.Result``, ``handplan.scenario.SCHEMA``, or a name a module
    imports, ``Surface``) links to where that object is documented: its defining module."""
    if node.get("refdomain") != "py" or not node.get("reftarget", "").replace(".", "").isidentifier():
        return None
    target, module, cls = node["reftarget"].lstrip("~."), node.get("py:module"), node.get("py:class")
    candidates = [f"{module}.{cls}.{target}"] if module and cls else []
    candidates += [f"{module}.{target}"] if module else []
    candidates.append(target)
    py = env.get_domain("py")
    last = target.rsplit(".", 1)[-1]
    for name in candidates:
        if not name.startswith("handplan."):
            continue
        obj = _lookup(name)
        if obj is None:
            continue
        for full in py.objects:
            if full != name and full.rsplit(".", 1)[-1] == last and _lookup(full) is obj:
                return py.resolve_xref(env, node["refdoc"], app.builder, "obj", full, node, contnode)
    return None


def _append_unlisted(app, docname, source):
    """A module added to a page's package since the page was written is documented at the page's end."""
    source[0] = pages.appended(docname, source[0])


def setup(app):
    app.connect("source-read", _append_unlisted)
    app.connect("autodoc-skip-member", _skip_namedtuple_fields)
    app.connect("missing-reference", _reexported_reference)
