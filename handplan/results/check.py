"""Reading a ``handplan-result/1`` file that may be anything: checked before it is used or drawn.

:func:`load_checked` opens the ``.npz`` as the zip archive it is and reads each array's ``.npy`` header
before its data, so nothing is allocated on a file's word alone:

- ``meta``: a 0-d text array of at most :data:`MAX_META_CHARS` characters, JSON nested at most
  :data:`MAX_META_DEPTH` deep (checked on the text, before decoding), a JSON object whose fields have
  the types of the format (``joint_names`` a list of strings, ``dt`` a positive number...);
- every array of the format: a real floating-point dtype (``mode`` and ``qp_count``: integers), the shape
  the format gives from ``N`` (the rows of ``qdot``, at most :data:`MAX_STEPS`), ``n`` joints and ``k``
  contacts, finite values, and ``mode`` within ``meta.mode_names``;
- declared sizes: the arrays' headers may declare at most :data:`MAX_EXPANSION` times the file's size in
  all (and at least :data:`MIN_BUDGET` bytes), so a small compressed file cannot unpack into gigabytes;
- arrays the format does not name are not read unless asked for (``extra``), and then within the same
  budget; object (pickled) arrays are never read.

Each failure is a :class:`handplan.results.ResultFormatError` (exit code 2 in the command), one line that
names the file and what is wrong.
"""

from __future__ import annotations

import json
import math
import os
import zipfile
from collections.abc import Iterable
from pathlib import Path
from typing import cast

import numpy as np

from handplan.results import FORMAT, STATE_ARRAYS, STEP_ARRAYS, ResultFormatError

#: Largest number of steps a plan may hold (the planner's own limit).
MAX_STEPS = 10**6
#: Largest number of joints and of contacts.
MAX_JOINTS, MAX_CONTACTS, MAX_MODES = 1000, 64, 16
#: ``meta``: at most this many characters, nested at most this deep.
MAX_META_CHARS, MAX_META_DEPTH = 16 * 2**20, 32
#: Declared array bytes allowed in all: this many times the file's size, and at least MIN_BUDGET.
MAX_EXPANSION, MIN_BUDGET = 50, 64 * 2**20
#: Extra arrays written by handplan 0.1, read and checked like the format's own when present (a file
#: without them still reads: the grip figures, added later, are then recomputed from the forces).
KNOWN_EXTRAS = {"contact_drift": ("k", 2), "qp_count": (), "cone_margin": ("k",), "min_normal_force": (),
                "min_cone_margin": (), "active": ("k",)}
_INTEGER = {"mode", "qp_count"}
#: Arrays of booleans (``active``: which contacts each step holds, finger gaiting).
_BOOLEAN = {"active"}


def _fail(path: Path, message: str) -> ResultFormatError:
    return ResultFormatError(f"{path}: {message}")


def json_depth(text: str) -> int:
    """How deep ``[`` and ``{`` nest in a JSON text (brackets inside strings not counted)."""
    depth = deepest = 0
    in_string = escaped = False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth -= 1
    return deepest


def _number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _str_list(v: object, most: int) -> bool:
    return isinstance(v, list) and len(v) <= most and all(isinstance(x, str) for x in v)


def check_meta(meta: object, path: Path) -> dict:
    """``meta`` decoded: a JSON object with the types of the format's fields (see the module docstring)."""
    if not isinstance(meta, dict):
        raise _fail(path, f"'meta' must be a JSON object, got a JSON {type(meta).__name__}")
    if meta.get("format") != FORMAT:
        raise _fail(path, f"format {str(meta.get('format'))[:80]!r}, expected {FORMAT!r}: not a handplan plan")
    if not _str_list(meta.get("joint_names"), MAX_JOINTS) or not meta["joint_names"]:
        raise _fail(path, f"meta.joint_names must be a list of 1 to {MAX_JOINTS} joint names")
    tips = meta.get("fingertips")
    if not (isinstance(tips, list) and 0 < len(tips) <= MAX_CONTACTS
            and all(isinstance(t, dict) and isinstance(t.get("link"), str) for t in tips)):
        raise _fail(path, f"meta.fingertips must be a list of 1 to {MAX_CONTACTS} objects, each with a 'link' name")
    names = meta.get("mode_names")
    if not _str_list(names, MAX_MODES) or not names or len(set(names)) != len(names):
        raise _fail(path, f"meta.mode_names must be a list of 1 to {MAX_MODES} distinct mode names, e.g. "
                          '["roll", "slide", "pure-roll"]')
    if not (_number(meta.get("dt")) and meta["dt"] > 0):
        raise _fail(path, f"meta.dt must be a positive number of seconds, got {str(meta.get('dt'))[:40]!r}")
    for key, ok, want in (("mu", lambda v: _number(v) and v >= 0, "a number >= 0"),
                          ("gravity", lambda v: isinstance(v, list) and len(v) == 3 and all(map(_number, v)),
                           "3 numbers [m/s^2]"),
                          ("steps_requested", lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0,
                           "an integer >= 0"),
                          ("object", lambda v: isinstance(v, dict), "an object"),
                          ("scenario", lambda v: isinstance(v, dict), "an object"),
                          ("motion", lambda v: isinstance(v, dict), "an object"),
                          ("urdf", lambda v: isinstance(v, (dict, str)), "an object {path, sha256}")):
        if key in meta and meta[key] is not None and not ok(meta[key]):
            raise _fail(path, f"meta.{key} must be {want}, got {str(meta[key])[:40]!r}")
    stopped = meta.get("stopped")
    if stopped is not None:
        if not (isinstance(stopped, dict) and isinstance(stopped.get("step"), int)
                and not isinstance(stopped.get("step"), bool) and stopped["step"] >= 0
                and _number(stopped.get("time")) and isinstance(stopped.get("reason"), str)
                and isinstance(stopped.get("message"), str)):
            raise _fail(path, "meta.stopped must be an object with step (an integer), time (a number), reason "
                              "and message (text)")
    return meta


def _header(zf: zipfile.ZipFile, info: zipfile.ZipInfo, path: Path) -> tuple[tuple[int, ...], bool, np.dtype]:
    """``(shape, fortran_order, dtype)`` of a member's ``.npy`` header (its data is not read)."""
    name = info.filename[:-4]
    try:
        with zf.open(info) as f:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                return np.lib.format.read_array_header_1_0(f, max_header_size=10000)
            if version == (2, 0):
                return np.lib.format.read_array_header_2_0(f, max_header_size=10000)
            raise ValueError(f"unsupported .npy version {version}")
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, SyntaxError) as err:
        raise _fail(path, f"array '{name}' is not a readable .npy array ({err})") from None


def _read(zf: zipfile.ZipFile, info: zipfile.ZipInfo, shape: tuple[int, ...], fortran: bool, dtype: np.dtype,
          path: Path) -> np.ndarray:
    """A member's data (its header already checked)."""
    name = info.filename[:-4]
    count = int(np.prod(shape, dtype=np.int64))
    array = np.empty(count, dtype=dtype)
    want = count * dtype.itemsize
    got = 0
    try:
        with zf.open(info) as f:
            version = np.lib.format.read_magic(f)
            (np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0)(
                f, max_header_size=10000)
            view = array.data.cast("B") if want else memoryview(b"")  # (array.data: its memoryview)
            while got < want:
                n = cast(zipfile.ZipExtFile, f).readinto(view[got:])  # what ZipFile.open reads with
                if not n:
                    break
                got += n
    except (OSError, EOFError, zipfile.BadZipFile) as err:
        raise _fail(path, f"array '{name}' cannot be read ({err})") from None
    if got != want:
        raise _fail(path, f"array '{name}' is truncated ({got} of {want} bytes)")
    return array.reshape(shape[::-1]).T if fortran else array.reshape(shape)


def load_checked(path: str | os.PathLike, extra: bool | Iterable[str] = ()) -> tuple[dict, dict]:
    """The arrays and ``meta`` of a ``handplan-result/1`` file, every check of the module docstring passed.

    Args:
        path: The ``.npz`` file.
        extra: Arrays beyond the format (and :data:`KNOWN_EXTRAS`) to read too: names, or ``True`` for all.

    Returns:
        ``(arrays, meta)``.

    Raises:
        ResultFormatError: The first check that fails, in one line naming the file.
    """
    path = Path(path)
    if not path.is_file():
        raise _fail(path, "no such result file")
    if not zipfile.is_zipfile(path):
        raise _fail(path, "not a readable .npz file: not a zip archive of .npy arrays, as handplan run writes")
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as err:
        raise _fail(path, f"not a readable .npz file ({err})") from None
    with zf:
        members = {i.filename[:-4]: i for i in zf.infolist() if i.filename.endswith(".npy")}
        if "meta" not in members:
            raise _fail(path, "no 'meta' array: not a handplan plan")
        meta = _read_meta(zf, members["meta"], path)
        missing = [k for k in (*STATE_ARRAYS, *STEP_ARRAYS) if k not in members]
        if missing:
            raise _fail(path, f"missing arrays {missing}")
        shape_q, _, _ = _header(zf, members["qdot"], path)
        N = shape_q[0] if len(shape_q) >= 1 else -1
        if not 0 <= N <= MAX_STEPS:
            raise _fail(path, f"array 'qdot' has shape {shape_q}: expected (N, n) with N at most {MAX_STEPS}")
        dims = {"n": len(meta["joint_names"]), "k": len(meta["fingertips"])}
        wanted = {name: (N + 1, tail) for name, tail in STATE_ARRAYS.items()}
        wanted.update({name: (N, tail) for name, tail in STEP_ARRAYS.items()})
        wanted.update({name: (N, tail) for name, tail in KNOWN_EXTRAS.items() if name in members})
        others = [m for m in members if m not in wanted and m != "meta"]
        chosen = others if extra is True else [m for m in (extra or ()) if m in members and m not in wanted]
        budget = max(MIN_BUDGET, MAX_EXPANSION * path.stat().st_size)
        plan = []
        for name in (*wanted, *chosen):
            shape, fortran, dtype = _header(zf, members[name], path)
            _check_header(name, shape, dtype, wanted.get(name), dims, N, path)
            size = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
            budget -= size
            if budget < 0:
                raise _fail(path, f"its arrays declare more data than a file of {path.stat().st_size} bytes can "
                                  f"hold (at most {MAX_EXPANSION}x its size): a damaged or hostile file")
            plan.append((name, shape, fortran, dtype))
        arrays = {name: _read(zf, members[name], shape, fortran, dtype, path) for name, shape, fortran, dtype in plan}
    _check_values(arrays, wanted, meta, path)
    return arrays, meta


def _check_header(name: str, shape: tuple[int, ...], dtype: np.dtype, wanted: tuple | None, dims: dict, N: int,
                  path: Path) -> None:
    """An array's declared shape and type: ``wanted`` its ``(rows, tail)`` for an array of the format
    (``None`` for another one, which only must not hold pickled objects)."""
    if wanted is not None:
        rows, tail = wanted
        want = (rows, *(dims.get(d, d) for d in tail))
        if tuple(shape) != want:
            raise _fail(path, f"array '{name}' has shape {tuple(shape)}, expected {want} (N = {N} steps, "
                              f"n = {dims['n']} joints, k = {dims['k']} contacts)")
        kind = "iu" if name in _INTEGER else "b" if name in _BOOLEAN else "f"
        if dtype.kind not in kind or dtype.hasobject:
            want_t = "integers" if name in _INTEGER else "booleans" if name in _BOOLEAN else \
                "real floating-point numbers"
            raise _fail(path, f"array '{name}' holds {dtype} values, expected {want_t}")
    elif dtype.hasobject:
        raise _fail(path, f"array '{name}' holds Python objects (pickled): not read")


def _check_values(arrays: dict, wanted: dict, meta: dict, path: Path) -> None:
    """The format's arrays as float64 (all finite) or int64, in place; the modes indices of
    ``meta.mode_names``."""
    for name in wanted:
        a = arrays[name]
        if a.dtype.kind == "f":
            arrays[name] = a = a.astype(np.float64, copy=False)
            if not np.all(np.isfinite(a)):
                bad = np.argwhere(~np.isfinite(a))[0]
                raise _fail(path, f"array '{name}' has a non-finite value ({a[tuple(bad)]}) at index "
                                  f"{tuple(int(i) for i in bad)}")
        elif a.dtype.kind == "b":
            arrays[name] = a.astype(np.bool_, copy=False)
        else:
            arrays[name] = a.astype(np.int64, copy=False)
    n_modes = len(meta["mode_names"])
    mode = arrays["mode"]
    if mode.size and (mode.min() < 0 or mode.max() >= n_modes):
        bad = mode[(mode < 0) | (mode >= n_modes)][0]
        raise _fail(path, f"array 'mode' holds {int(bad)}, not an index of meta.mode_names (0 to {n_modes - 1})")
    if "active" in arrays:
        _check_active(arrays, meta["mode_names"], path)


def _check_active(arrays: dict, names: list, path: Path) -> None:
    """A released contact (``active`` false) has the mode ``free`` and no force; a held one another mode."""
    active = arrays["active"]
    if "free" not in names:
        if not active.all():
            raise _fail(path, "array 'active' releases a contact but meta.mode_names has no 'free' mode")
        return
    free = arrays["mode"] == names.index("free")
    if np.any(free != ~active):
        s, i = (int(x) for x in np.argwhere(free != ~active)[0])
        raise _fail(path, f"step {s}, contact {i}: 'active' is {bool(active[s, i])} but its mode is "
                          f"{names[int(arrays['mode'][s, i])]!r} (a released contact, and only one, is 'free')")
    force = np.abs(arrays["contact_force"][~active])
    if force.size and force.max() > 0:
        raise _fail(path, f"a released contact carries a force ({force.max():.3g} N): a released finger does not "
                          "touch the object")


def _read_meta(zf: zipfile.ZipFile, info: zipfile.ZipInfo, path: Path) -> dict:
    shape, fortran, dtype = _header(zf, info, path)
    if tuple(shape) != () or dtype.kind != "U":
        raise _fail(path, f"'meta' must be a 0-d text array holding JSON, got a {dtype} array of shape {tuple(shape)}")
    if dtype.itemsize // 4 > MAX_META_CHARS:
        raise _fail(path, f"'meta' is {dtype.itemsize // 4} characters long, more than {MAX_META_CHARS}")
    text = str(_read(zf, info, shape, fortran, dtype, path)[()])
    depth = json_depth(text)
    if depth > MAX_META_DEPTH:
        raise _fail(path, f"'meta' nests {depth} levels deep, more than {MAX_META_DEPTH}: not a handplan plan")
    try:
        meta = json.loads(text)
    except (ValueError, RecursionError) as err:
        raise _fail(path, f"'meta' is not valid JSON ({err})") from None
    return check_meta(meta, path)


__all__ = ["KNOWN_EXTRAS", "MAX_EXPANSION", "MAX_META_DEPTH", "MAX_STEPS", "MIN_BUDGET", "check_meta",
           "json_depth", "load_checked"]
