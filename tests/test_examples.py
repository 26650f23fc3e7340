"""The scenarios shipped in ``examples/``: each one runs with ``handplan run`` and plans every step, and
its saved plan obeys the laws of the paper's task, recomputed from the file.

Each scenario is run once through the command line (``handplan run examples/<name>.toml -o ...``) and
read back with ``read_result``. The checks use only the file's arrays and ``meta`` plus the URDF named
in ``meta.urdf`` (loaded with Pinocchio; its sha256 must match) for the fingertips' motion, by the shared
laws of ``tests/laws.py``:

1. every step planned (no ``meta.stopped``, as many steps as requested);
2. force and moment balance about the centre of mass, with gravity and inertia [1e-8 N, N m];
3. friction cone [1e-9 N]; sliding contacts that slip: force on the cone's edge, opposed to the slip;
4. rolling contacts: slip measured from the two bodies' saved motion (finite differences) below
   1e-3 m/s and equal to the saved relative velocity to first order;
5. max |gap| <= 1e-6 m, saved and recomputed from the saved poses (tip sphere against the object);
6. joint, velocity and force limits.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from laws import (
    balance_residual,
    cone_excess,
    force_parts,
    limit_excess,
    quat_matrix,
    recomputed_gap,
    rolling_slip,
    rotation_vector,
    sliding_friction,
    urdf_model,
)

from handplan.cli import main
from handplan.results import read_result

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCENARIOS = ["allegro_sphere", "allegro_cylinder", "paper_ellipsoid"]
SLIDE = 1
BALANCE_TOL = 1e-8
GAP_TOL = 1e-6


@pytest.fixture(scope="module")
def plans(tmp_path_factory):
    folder = tmp_path_factory.mktemp("examples")
    return {"folder": folder, "cache": {}}


def plan(plans, name):
    cache = plans["cache"]
    if name not in cache:
        out = plans["folder"] / f"{name}.npz"
        code = main(["run", str(EXAMPLES / f"{name}.toml"), "-o", str(out), "-q"])
        assert code == 0, f"handplan run examples/{name}.toml exited with {code}"
        r = read_result(out)
        cache[name] = (r, urdf_model(r))
    return cache[name]


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_step_is_planned(plans, name):
    r, _ = plan(plans, name)
    assert "stopped" not in r.meta
    assert r.n_steps == r.meta["steps_requested"] >= 60
    assert np.all(np.isfinite(r.qdot)) and np.all(np.isfinite(r.contact_force))
    # the object followed the motion: it turned by peak * (ramp + hold) about the axis
    m = r.meta["scenario"]["motion"]
    R0, R1 = quat_matrix(r.object_pose[0, 3:]), quat_matrix(r.object_pose[-1, 3:])
    turn = rotation_vector(R1 @ R0.T)
    axis = np.array(m["axis"]) / np.linalg.norm(m["axis"])
    assert np.allclose(turn, m["peak"] * (m["ramp"] + m["hold"]) * axis, atol=1e-9)


@pytest.mark.parametrize("name", SCENARIOS)
def test_force_and_moment_balance(plans, name):
    r, _ = plan(plans, name)
    fres, mres = balance_residual(r)
    worst_f, worst_m = fres.max(), mres.max()
    assert worst_f <= BALANCE_TOL and worst_m <= BALANCE_TOL, (worst_f, worst_m)
    # not trivial: the contacts carry the weight
    m, g = r.meta["object"]["mass"], np.array(r.meta["gravity"], dtype=float)
    assert np.abs(r.contact_force).sum(axis=(1, 2)).min() >= 0.9 * m * np.linalg.norm(g)


@pytest.mark.parametrize("name", SCENARIOS)
def test_friction_cone(plans, name):
    r, _ = plan(plans, name)
    Fn, Ft, _ = force_parts(r)
    assert Fn.min() >= -1e-9
    assert cone_excess(Ft, Fn, r.meta["mu"]).max() <= 1e-9
    law = sliding_friction(r, SLIDE)
    if law.slipping.any():
        assert law.edge.max() <= 1e-6 and law.against.max() <= 1e-6


@pytest.mark.parametrize("name", SCENARIOS)
def test_rolling_contacts_do_not_slip(plans, name):
    r, model = plan(plans, name)
    law = rolling_slip(r, model, SLIDE)
    assert law.measured.max() < 1e-3, law.measured.max()   # surface speeds are ~0.03 m/s
    assert law.saved.max() < 1e-9
    assert law.slip_gap < 1e-4
    # the saved spin is the rate at the step's start; the measured one averages it over the step, during
    # which the fingers' non-parallel joints (the Allegro's abduction) turn the tip's angular velocity:
    # an O(dt) difference (measured: 2.4e-4 rad/s at most, spins up to 6e-3 rad/s)
    assert law.spin_gap < 1e-3


@pytest.mark.parametrize("name", SCENARIOS)
def test_gap(plans, name):
    r, model = plan(plans, name)
    assert np.abs(r.gap).max() <= GAP_TOL
    gaps = recomputed_gap(r, model)
    assert np.abs(gaps - r.gap).max() < 1e-9
    assert np.abs(gaps).max() <= GAP_TOL


@pytest.mark.parametrize("name", SCENARIOS)
def test_limits(plans, name):
    r, model = plan(plans, name)
    lim = r.meta["scenario"]["limits"]
    excess = limit_excess(r, model.lowerPositionLimit, model.upperPositionLimit, lim["velocity"],
                          lim["acceleration"], lim["force_min"], lim["force_max"])
    assert excess["position"] <= 1e-9, excess
    assert max(excess["velocity"], excess["acceleration"], excess["force"]) <= 1e-7, excess


def test_the_ellipsoid_example_slides_and_the_allegro_ones_roll(plans):
    r, _ = plan(plans, "paper_ellipsoid")
    assert (r.mode == SLIDE).any() and (r.mode != SLIDE).any()
    for name in ("allegro_sphere", "allegro_cylinder"):
        r, _ = plan(plans, name)
        assert r.n_contacts == 4 and np.all(r.mode == 0)
        assert [f["name"] for f in r.meta["fingertips"]] == ["index", "middle", "ring", "thumb"]
