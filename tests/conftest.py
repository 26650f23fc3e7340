"""The test session's one setting: the processes the tests start import the same ``handplan`` as the tests.

``python -m pytest`` from a checkout imports the checkout's ``handplan`` (the current folder comes first on
``sys.path``), while a ``python -m handplan`` started in a temporary folder would import the installed copy
(CI installs with ``pip install ".[test]"``, not in editable mode). Both are the same code, but at two
paths: the Numba kernels' on-disk cache is kept per source file, so on a fresh clone every kernel was
compiled twice, once for each copy (about 80 s of CPU each), and a subprocess could test a stale install.
The checkout is put first on ``PYTHONPATH`` for every process the tests start (the tests that build their
own environment from ``os.environ`` keep it)."""

from __future__ import annotations

import os
from pathlib import Path

import handplan

ROOT = Path(__file__).resolve().parents[1]


def pytest_configure(config) -> None:
    if Path(handplan.__file__).resolve().parent.parent == ROOT:  # the checkout's handplan, not an install
        paths = [str(ROOT), *(p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p)]
        os.environ["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(paths))
