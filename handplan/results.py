"""The saved plan: the ``handplan-result/1`` file (``docs/result-format.md``).

One ``.npz`` that can be audited without handplan: SI units, palm (world) frame unless said otherwise.
State arrays have ``N+1`` rows (the state at each time), step arrays ``N`` rows (what the step from
``t[i]`` to ``t[i+1]`` decided). ``meta`` is a 0-d array holding one JSON string.

Files are written atomically: to a temporary file in the same folder, then renamed over the target, so
a crash never leaves a half-written result.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .exceptions import HandplanError

FORMAT = "handplan-result/1"

#: State arrays (N+1 rows) and their trailing shapes ("n" joints, "k" contacts).
STATE_ARRAYS = {
    "t": (), "q": ("n",), "object_pose": (7,), "contact_point": ("k", 3), "object_normal": ("k", 3),
    "u_object": ("k", 2), "u_finger": ("k", 2), "psi": ("k",), "gap": ("k",),
}
#: Step arrays (N rows).
STEP_ARRAYS = {
    "qdot": ("n",), "object_twist": (6,), "object_accel": (6,), "contact_force": ("k", 3),
    "slip_velocity": ("k", 3), "spin": ("k",), "mode": ("k",), "objective": (), "solve_time": (),
}


class ResultFormatError(HandplanError):
    """A file is not a readable ``handplan-result/1`` plan."""


@dataclass(frozen=True)
class Result:
    """A plan read back from a ``handplan-result/1`` file.

    Arrays are attributes (``result.q``, ``result.contact_force``...); ``meta`` is the decoded JSON.
    """

    arrays: dict
    meta: dict
    path: Path | None = None

    def __getattr__(self, name):
        arrays = object.__getattribute__(self, "arrays")
        if name in arrays:
            return arrays[name]
        raise AttributeError(name)

    @property
    def n_steps(self) -> int:
        """Number of steps N."""
        return int(self.arrays["qdot"].shape[0])

    @property
    def n_contacts(self) -> int:
        """Number of contacts k."""
        return int(self.arrays["gap"].shape[1])

    @property
    def mode_names(self) -> list:
        """Names of the contact modes, indexed by ``mode``."""
        return list(self.meta["mode_names"])

    @property
    def stopped(self) -> dict | None:
        """``meta.stopped``: ``{"step", "time", "reason", "message"}`` when the run stopped early."""
        return self.meta.get("stopped")

    @property
    def finger_names(self) -> list:
        """Finger names in contact order."""
        return [f.get("name", f["link"]) for f in self.meta["fingertips"]]


def write_result(path, arrays: dict, meta: dict) -> Path:
    """Write a plan atomically.

    Args:
        path: Target ``.npz`` path.
        arrays: Every array of :data:`STATE_ARRAYS` and :data:`STEP_ARRAYS` (extra arrays allowed).
        meta: The ``meta`` dictionary (``format`` is set here).

    Returns:
        The path written.
    """
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"format": FORMAT, **meta}
    payload = {k: np.ascontiguousarray(v) for k, v in arrays.items()}
    payload["meta"] = np.array(json.dumps(meta, sort_keys=True))
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}-", suffix=".npz.part", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **payload)
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600 files; results are meant to be shared
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def read_result(path) -> Result:
    """Read a ``handplan-result/1`` file.

    Raises:
        ResultFormatError: If the file is missing, not an ``.npz``, not of this format, or its arrays
            do not have the shapes of the format.
    """
    path = Path(path)
    if not path.is_file():
        raise ResultFormatError(f"{path}: no such result file")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as err:
        raise ResultFormatError(f"{path}: not a readable .npz file ({err})") from None
    if "meta" not in arrays:
        raise ResultFormatError(f"{path}: no 'meta' array: not a handplan result")
    try:
        meta = json.loads(str(arrays.pop("meta")[()]))
    except (ValueError, TypeError) as err:
        raise ResultFormatError(f"{path}: 'meta' is not valid JSON ({err})") from None
    if meta.get("format") != FORMAT:
        raise ResultFormatError(f"{path}: format {meta.get('format')!r}, expected {FORMAT!r}")
    missing = [k for k in (*STATE_ARRAYS, *STEP_ARRAYS) if k not in arrays]
    if missing:
        raise ResultFormatError(f"{path}: missing arrays {missing}")
    N = arrays["qdot"].shape[0]
    n = len(meta.get("joint_names", []))
    k = len(meta.get("fingertips", []))
    dims = {"n": n, "k": k}
    for table, rows in ((STATE_ARRAYS, N + 1), (STEP_ARRAYS, N)):
        for name, tail in table.items():
            want = (rows, *(dims.get(d, d) for d in tail))
            if arrays[name].shape != want:
                raise ResultFormatError(f"{path}: array '{name}' has shape {arrays[name].shape}, expected {want}")
    return Result(arrays, meta, path)
