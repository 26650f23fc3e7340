"""Bad result files through ``handplan plot`` (and ``read_result``): exit 2 and one line, nothing drawn.

Each case takes a real plan (3 steps of the paper's task, written by the planner), breaks one thing in
its ``.npz`` with NumPy or zipfile (as a damaged or hostile file would), and runs the command on it.
"""

from __future__ import annotations

import io
import json
import subprocess
import sys
import tracemalloc
import zipfile

import numpy as np
import pytest

from handplan.cli import main
from handplan.results import ResultFormatError, read_result


@pytest.fixture(scope="module")
def plan(tmp_path_factory):
    from handplan.scenario import build_planner, load_scenario

    path = tmp_path_factory.mktemp("plan") / "plan.npz"
    build_planner(load_scenario(overrides={"planner.steps": 3})[0]).run(out=path)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays.pop("meta")))
    return arrays, meta


def save(path, arrays, meta, raw_meta=None):
    payload = dict(arrays)
    payload["meta"] = np.array(json.dumps(meta) if raw_meta is None else raw_meta)
    np.savez(path, **payload)
    return path


def changed(plan, **kw):
    arrays, meta = plan
    arrays = {k: v.copy() for k, v in arrays.items()}
    meta = json.loads(json.dumps(meta))
    for key, value in kw.items():
        if key.startswith("meta_"):
            name = key[len("meta_"):]
            if value is None:
                meta.pop(name, None)
            else:
                meta[name] = value
        elif value is None:
            arrays.pop(key)
        else:
            arrays[key] = value
    return arrays, meta


def _mode(plan, value):
    m = plan[0]["mode"].copy()
    m[0, 0] = value
    return m


CASES = [
    ("meta-list", lambda p: (*changed(p), json.dumps([1, 2])), ["'meta' must be a JSON object", "list"]),
    ("meta-number", lambda p: (*changed(p), "3.5"), ["'meta' must be a JSON object", "float"]),
    ("meta-deep", lambda p: (*changed(p), "[" * 100_000 + "]" * 100_000), ["nests 100000 levels deep"]),
    ("meta-not-json", lambda p: (*changed(p), "{not json"), ["'meta' is not valid JSON"]),
    ("meta-bytes", lambda p: (*changed(p), np.array(b"{}")), ["'meta' must be a 0-d text array"]),
    ("float-mode", lambda p: (*changed(p, mode=p[0]["mode"].astype(float)), None),
     ["array 'mode' holds float64 values, expected integers"]),
    ("no-mode-names", lambda p: (*changed(p, meta_mode_names=None), None), ["meta.mode_names must be a list"]),
    ("dt-string", lambda p: (*changed(p, meta_dt="0.005"), None), ["meta.dt must be a positive number", "'0.005'"]),
    ("string-array", lambda p: (*changed(p, q=p[0]["q"].astype(str)), None), ["array 'q' holds <U", "expected real"]),
    ("complex-array", lambda p: (*changed(p, contact_force=p[0]["contact_force"] * (1 + 1j)), None),
     ["array 'contact_force' holds complex128 values"]),
    ("mode-99", lambda p: (*changed(p, mode=_mode(p, 99)), None), ["array 'mode' holds 99", "0 to 3"]),
    ("mode-minus-5", lambda p: (*changed(p, mode=_mode(p, -5)), None), ["array 'mode' holds -5"]),
    ("nan-gap", lambda p: (*changed(p, gap=np.where(np.eye(4, 3) > 0, np.nan, p[0]["gap"])), None),
     ["array 'gap' has a non-finite value (nan) at index (0, 0)"]),
    ("wrong-shape", lambda p: (*changed(p, psi=p[0]["psi"][:, :2]), None), ["array 'psi' has shape (4, 2)",
                                                                             "expected (4, 3)"]),
    ("missing-array", lambda p: (*changed(p, spin=None), None), ["missing arrays ['spin']"]),
    ("object-array", lambda p: (*changed(p, objective=np.array([{}, {}, {}], dtype=object)), None),
     ["array 'objective' holds object values"]),
    ("fingertips-not-list", lambda p: (*changed(p, meta_fingertips={"link": "x"}), None),
     ["meta.fingertips must be a list"]),
    ("stopped-bad", lambda p: (*changed(p, meta_stopped={"step": "3"}), None), ["meta.stopped must be an object"]),
    ("wrong-format", lambda p: (*changed(p, meta_format="other/2"), None), ["format 'other/2'", "not a handplan plan"]),
]


@pytest.mark.parametrize("make, fragments", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_bad_result_file_stops_the_plot_with_exit_2(tmp_path, capsys, plan, make, fragments):
    arrays, meta, raw = make(plan)
    if isinstance(raw, np.ndarray):
        payload = dict(arrays, meta=raw)
        np.savez(tmp_path / "bad.npz", **payload)
        path = tmp_path / "bad.npz"
    else:
        path = save(tmp_path / "bad.npz", arrays, meta, raw)
    code = main(["plot", str(path), "-o", str(tmp_path / "figs")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith(f"handplan: {path}: "), err
    for fragment in fragments:
        assert fragment in err, (fragment, err)
    assert not (tmp_path / "figs").exists() or not any((tmp_path / "figs").iterdir())


def test_a_text_file_is_not_a_plan(tmp_path, capsys):
    path = tmp_path / "notes.npz"
    path.write_text("just some text\n")
    assert main(["plot", str(path), "-o", str(tmp_path / "figs")]) == 2
    err = capsys.readouterr().err
    assert "not a readable .npz file: not a zip archive" in err and "allow_pickle" not in err and err.count("\n") == 1


def test_the_good_plan_reads(plan, tmp_path):
    r = read_result(save(tmp_path / "good.npz", *plan))
    assert r.n_steps == 3 and r.q.flags.writeable and r.mode.dtype == np.int64


def _huge_member(path, name: str, shape, body: bytes = b"") -> None:
    """Add an array to a zip whose .npy header declares ``shape`` float64s, with ``body`` as its data."""
    header = np.lib.format.header_data_from_array_1_0(np.zeros(0))
    header["shape"] = tuple(shape)
    f = io.BytesIO()
    np.lib.format.write_array_header_1_0(f, header)
    with zipfile.ZipFile(path, "a") as zf:
        zf.writestr(name + ".npy", f.getvalue() + body)


def test_an_extra_array_is_not_read_unless_asked_and_its_declared_size_is_limited(plan, tmp_path):
    path = save(tmp_path / "plan.npz", *plan)
    _huge_member(path, "bomb", (200_000_000,), b"\0" * 1024)  # declares 1.6 GB, holds 1 kB
    tracemalloc.start()
    try:
        r = read_result(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert "bomb" not in r.arrays and peak < 50 * 2**20
    with pytest.raises(ResultFormatError, match="declare more data than a file of"):
        read_result(path, extra=True)
    with pytest.raises(ResultFormatError, match="declare more data"):
        read_result(path, extra=["bomb"])


def test_a_deflate_bomb_is_refused_before_it_is_unpacked(plan, tmp_path):
    """A real compressed member: 200 MB of zeros in ~200 kB of deflate."""
    path = save(tmp_path / "plan.npz", *plan)
    header = np.lib.format.header_data_from_array_1_0(np.zeros(0))
    header["shape"] = (25_000_000,)
    f = io.BytesIO()
    np.lib.format.write_array_header_1_0(f, header)
    with zipfile.ZipFile(path, "a", compression=zipfile.ZIP_DEFLATED) as zf:
        with zf.open("bomb.npy", "w", force_zip64=True) as member:
            member.write(f.getvalue())
            zeros = bytes(2**20)
            for _ in range(200):
                member.write(zeros)
    assert path.stat().st_size < 2 * 2**20
    tracemalloc.start()
    try:
        with pytest.raises(ResultFormatError, match="at most 50x its size"):
            read_result(path, extra=True)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 50 * 2**20
    assert read_result(path).n_steps == 3


def test_a_bad_plan_to_view_exits_2_without_a_traceback(plan, tmp_path):
    arrays, meta = changed(plan, mode=_mode(plan, 99))
    path = save(tmp_path / "bad.npz", arrays, meta)
    proc = subprocess.run([sys.executable, "-m", "handplan", "view", str(path), "--html", str(tmp_path / "v.html")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and "array 'mode' holds 99" in proc.stderr
    assert not (tmp_path / "v.html").exists()
