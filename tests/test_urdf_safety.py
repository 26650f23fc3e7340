"""URDFs from anyone: their meshes confined to their folders, their size and structure limited.

The hostile URDFs are the paper hand's with one ``<visual>`` mesh added that points outside its folder
(``package://hand/../secret/secret.stl``, an absolute path, a ``file://`` URI, a symbolic link), or with a
DOCTYPE, an XInclude, too many links, too many bytes. A real binary STL is the "secret". Each is given to
``handplan view --html`` (through a plan whose ``meta.urdf`` names it) and to ``handplan run`` (as
``hand.urdf``): exit 2, one line naming the file; the secret is never opened (a Python audit hook in the
child process records every file it opens) and never in the page.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from handplan.cli import main
from handplan.scenario import DEFAULT_SCENARIO

ROOT = Path(__file__).resolve().parents[1]
PAPER_URDF = ROOT / "urdf" / "paper_hand.urdf"
TIPS = ("finger1_tip", "finger2_tip", "finger3_tip")
SECRET = b"SECRET-STL-HEADER"
AUDIT = """
import sys, json
opened = []
def hook(event, args):
    if event == "open" and isinstance(args[0], str):
        opened.append(args[0])
sys.addaudithook(hook)
from handplan.cli import main
code = main(sys.argv[2:])
open(sys.argv[1], "w").write(json.dumps(opened))
sys.exit(code)
"""


def _stl(path: Path) -> None:
    tri = struct.pack("<12fH", *([0.0] * 3 + [0, 0, 0, 0.01, 0, 0, 0, 0.01, 0]), 0)
    path.write_bytes(SECRET.ljust(80, b" ") + struct.pack("<I", 1) + tri)


@pytest.fixture()
def tree(tmp_path):
    """``tmp/hand/urdf/`` (the URDF's folder, in a package named hand) and ``tmp/secret/secret.stl``."""
    (tmp_path / "hand" / "urdf").mkdir(parents=True)
    (tmp_path / "hand" / "meshes").mkdir()
    (tmp_path / "secret").mkdir()
    _stl(tmp_path / "secret" / "secret.stl")
    _stl(tmp_path / "hand" / "meshes" / "ok.stl")
    os.symlink(tmp_path / "secret" / "secret.stl", tmp_path / "hand" / "meshes" / "link.stl")
    return tmp_path


def urdf_with_mesh(tree: Path, filename: str, name: str = "evil.urdf") -> Path:
    text = PAPER_URDF.read_text().replace(
        "<visual>", f'<visual><geometry><mesh filename="{filename}"/></geometry></visual><visual>', 1)
    path = tree / "hand" / "urdf" / name
    path.write_text(text)
    return path


def plan_for(urdf: Path, tmp_path: Path) -> Path:
    """A 2-step plan of the paper's task whose meta names ``urdf`` as its hand."""
    out = tmp_path / "plan.npz"
    assert main(["run", "--steps", "2", "-q", "-o", str(out)]) == 0
    with np.load(out) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays.pop("meta")))
    meta["urdf"] = {"path": str(urdf)}
    np.savez(out, meta=np.array(json.dumps(meta)), **arrays)
    return out


def run_audited(tmp_path: Path, *argv: str) -> tuple[int, str, list[str]]:
    log = tmp_path / "opened.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.run([sys.executable, "-c", AUDIT, str(log), *argv], capture_output=True, text=True,
                          timeout=120, cwd=tmp_path, env=env)
    opened = json.loads(log.read_text()) if log.exists() else []
    return proc.returncode, proc.stderr, opened


OUTSIDE = {
    "package-dotdot": "package://hand/../secret/secret.stl",
    "absolute": "{tree}/secret/secret.stl",
    "file-uri": "file://{tree}/secret/secret.stl",
    "relative-dotdot": "../../secret/secret.stl",
    "symlink": "package://hand/meshes/link.stl",
}


@pytest.mark.parametrize("ref", OUTSIDE.values(), ids=OUTSIDE.keys())
def test_a_mesh_outside_the_urdf_folder_is_never_read_by_the_viewer(tree, ref):
    urdf = urdf_with_mesh(tree, ref.format(tree=tree))
    plan = plan_for(urdf, tree)
    html = tree / "view.html"
    code, err, opened = run_audited(tree, "view", str(plan), "--html", str(html))
    assert code == 2, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert "outside its folder and its package folders" in err and str(urdf) in err and "secret.stl" in err
    assert not html.exists()
    assert not [p for p in opened if str(tree / "secret") in p], opened
    assert any(p.endswith("plan.npz") for p in opened)  # the hook did record the files opened


@pytest.mark.parametrize("ref", OUTSIDE.values(), ids=OUTSIDE.keys())
def test_a_mesh_outside_the_urdf_folder_stops_the_run(tree, ref, capsys):
    urdf = urdf_with_mesh(tree, ref.format(tree=tree))
    scenario = tree / "s.toml"
    body = DEFAULT_SCENARIO.read_text().split("[object]", 1)[1]
    hand = f'[hand]\nurdf = "{urdf}"\n' + "".join(f'[[hand.fingertips]]\nlink = "{t}"\nradius = 0.01\n' for t in TIPS)
    scenario.write_text(hand + "\n[object]" + body)
    code = main(["run", str(scenario), "--steps", "2", "-q", "-o", str(tree / "o.npz")])
    err = capsys.readouterr().err
    assert code == 2 and "outside its folder" in err and err.count("\n") == 1, err


def test_a_mesh_inside_its_package_is_drawn(tree):
    urdf = urdf_with_mesh(tree, "package://hand/meshes/ok.stl", "good.urdf")
    plan = plan_for(urdf, tree)
    html = tree / "view.html"
    code, err, _ = run_audited(tree, "view", str(plan), "--html", str(html))
    assert code == 0, err
    assert html.is_file()


@pytest.mark.parametrize("text, fragment", [
    ('<?xml version="1.0"?>\n<!DOCTYPE robot [<!ENTITY s SYSTEM "file:///etc/passwd">]>\n<robot name="r">'
     '<link name="&s;"/></robot>', "has a DOCTYPE"),
    ('<robot name="r" xmlns:xi="http://www.w3.org/2001/XInclude"><xi:include href="/etc/passwd"/></robot>',
     "includes another file (/etc/passwd)"),
    ('<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro"><xacro:include filename="../x.xacro"/></robot>',
     "includes another file (../x.xacro)"),
], ids=["entity", "xinclude", "xacro-include"])
def test_nothing_is_included(tmp_path, capsys, text, fragment):
    path = tmp_path / "r.urdf"
    path.write_text(text)
    from handplan.exceptions import ModelError
    from handplan.model.urdf_safety import check_urdf

    with pytest.raises(ModelError, match=fragment.replace("(", r"\(").replace(")", r"\)")):
        check_urdf(path)


def _chain(n: int) -> str:
    out = ['<robot name="big">', '<link name="palm"/>']
    for i in range(n):
        parent = "palm" if i == 0 else f"l{i - 1}"
        out.append(f'<link name="l{i}"/><joint name="j{i}" type="revolute"><parent link="{parent}"/>'
                   f'<child link="l{i}"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/>'
                   "</joint>")
    return "\n".join(out + ["</robot>"])


def test_a_large_urdf_is_refused_before_it_is_read(tmp_path, monkeypatch):
    from handplan.exceptions import ModelError
    from handplan.model.urdf_safety import check_urdf

    path = tmp_path / "big.urdf"
    path.write_text(_chain(3) + "<!--" + "x" * (5 * 2**20) + "-->")
    with pytest.raises(ModelError, match=r"is 5.0 MiB, more than the 4.0 MiB allowed.*HANDPLAN_MAX_URDF_BYTES"):
        check_urdf(path)
    monkeypatch.setenv("HANDPLAN_MAX_URDF_BYTES", "16M")
    assert check_urdf(path).joints == 3


def test_a_urdf_with_too_many_links_is_refused(tmp_path):
    """A 4,000-link chain crashes Pinocchio's recursive parser (a segmentation fault): it is refused first."""
    from handplan.exceptions import ModelError
    from handplan.model.hand import HandModel, sphere_fingertip

    path = tmp_path / "chain.urdf"
    path.write_text(_chain(4000))
    with pytest.raises(ModelError, match="4000 joints and 4001 links, more than the 1000"):
        HandModel(path, [sphere_fingertip("l3999", 0.01)])


def test_the_allegro_hand_is_drawn_from_its_package():
    from handplan.exceptions import ModelError
    from handplan.model.catalogue import allegro_hand

    try:
        hand = allegro_hand("right")
    except ModelError as err:
        pytest.skip(f"example-robot-data is not installed: {err}")
    from handplan.viewer import HandScene, recording_visualizer

    scene = HandScene(recording_visualizer(), hand.urdf_path, [t.meta() for t in hand.fingertips],
                      {"shape": "sphere", "radius": 0.05}, package_dirs=hand.package_dirs)
    paths = [g.meshPath for g in scene.visual_model.geometryObjects]
    assert paths and all(Path(p).is_file() and "example-robot-data" in p for p in paths)
