"""Contact kinematics: Montana's equations against a finite-difference geometric solve.

The recipe of ``docs/conventions.md``: for random contact coordinates ``(u_o, u_f, psi)`` place the
object at identity and the fingertip so that the two Gauss frames satisfy the contact relation, give
the bodies random twists whose relative velocity has ``vz = 0``, move them by ``+-dt``, solve the
contact geometrically and compare the central differences with ``montana_rates``.

The reference here is independent of handplan: the charts are written out again (NumPy, complex-safe),
their tangents come from the complex step, the Gauss frames, the pose and the relative velocity are
built from the definitions, and the geometric solve is ``scipy.optimize.least_squares`` on
``(u_o, u_f)`` (separation along the normal, normals opposite). handplan only provides the surface
geometry (``Surface.at``) fed to ``montana_rates``.
"""

from __future__ import annotations

import math
import zlib

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from handplan.exceptions import SingularContactError
from handplan.geometry.contact import solve_contact
from handplan.geometry.contact_kinematics import (
    a_psi,
    contact_angle,
    finger_chart_pose,
    montana_rates,
    r_psi,
    relative_curvature,
    relative_velocity,
)
from handplan.geometry.surfaces import Cylinder, Ellipsoid, GenericSurface, Plane, Sphere, Torus

PI = math.pi
DT = 1e-5
RTOL = 1e-6  # of the rates' norm (docs/conventions.md); the agreement observed is ~1e-9


# --- independent charts ---------------------------------------------------------------------------

def ellipsoid_chart(A, B, C):
    return lambda u: np.array([A * np.cos(u[0]) * np.cos(u[1]), -B * np.cos(u[0]) * np.sin(u[1]), C * np.sin(u[0])])


def sphere_chart(r):
    return ellipsoid_chart(r, r, r)


def cylinder_chart(R):
    return lambda u: np.array([u[1] + 0 * u[0], -R * np.sin(u[0]), R * np.cos(u[0])])


def torus_chart(R, r):
    return lambda u: np.array([(R + r * np.cos(u[1])) * np.cos(u[0]), (R + r * np.cos(u[1])) * np.sin(u[0]),
                               r * np.sin(u[1])])


def plane_chart(u):
    return np.array([u[0], u[1], 0 * u[0]])


def bumpy_chart(u):
    rho = 1.0 + 0.05 * np.sin(2 * u[0]) * np.cos(3 * u[1]) + 0.03 * np.sin(u[1])
    return rho * np.array([np.cos(u[0]) * np.cos(u[1]), -np.cos(u[0]) * np.sin(u[1]), np.sin(u[0])])


def bumpy_math(u):
    """bumpy_chart with math.* on Python floats (rejects complex input: the finite-difference path)."""
    a, b = np.asarray(u).tolist()
    rho = 1.0 + 0.05 * math.sin(2 * a) * math.cos(3 * b) + 0.03 * math.sin(b)
    return [rho * math.cos(a) * math.cos(b), -rho * math.cos(a) * math.sin(b), rho * math.sin(a)]


SPHERE_BOUNDS = dict(bounds=((-PI / 2, PI / 2), (-PI, PI)), open_bounds=((True, True), (False, False)))


def tangents(chart, u):
    h = 1e-30
    u = np.asarray(u, dtype=float)
    return np.column_stack([np.imag(chart(u + 1j * h * e)) / h for e in np.eye(2)])


def gauss_frame(chart, u):
    """Gauss frame from the definition: x = c_u1/|c_u1|, n = c_u1 x c_u2 normalised, y = n x x."""
    cu = tangents(chart, u)
    x = cu[:, 0] / np.linalg.norm(cu[:, 0])
    n = np.cross(cu[:, 0], cu[:, 1])
    n /= np.linalg.norm(n)
    return np.column_stack((x, np.cross(n, x), n))


def point(chart, u):
    return np.real(np.asarray(chart(np.asarray(u, dtype=float)), dtype=complex))


def psi_from_frames(Lo, Lf):
    """x_f in L_o is (cos psi, -sin psi, 0)."""
    xf = Lo.T @ Lf[:, 0]
    return math.atan2(-xf[1], xf[0])


def geometric_solve(co, cf, Ro, po, Rf, pf, guess):
    """(u_o, u_f, psi, gap): tangential separation zero and normals opposite, by least squares."""
    def res(z):
        Lo = Ro @ gauss_frame(co, z[:2])
        nf = Rf @ gauss_frame(cf, z[2:])[:, 2]
        d = pf + Rf @ point(cf, z[2:]) - po - Ro @ point(co, z[:2])
        return np.concatenate((Lo[:, :2].T @ d, Lo[:, :2].T @ nf))

    sol = least_squares(res, np.asarray(guess, dtype=float), method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    uo, uf = sol.x[:2], sol.x[2:]
    Lo, Lf = Ro @ gauss_frame(co, uo), Rf @ gauss_frame(cf, uf)
    assert np.max(np.abs(sol.fun)) < 1e-13, f"reference solve did not converge: {sol.fun}"
    assert Lo[:, 2] @ Lf[:, 2] < -0.99, "reference solve found parallel, not opposite, normals"
    gap = Lo[:, 2] @ (pf + Rf @ point(cf, uf) - po - Ro @ point(co, uo))
    return uo, uf, psi_from_frames(Lo, Lf), gap


def contact_pose(co, cf, uo, uf, psi, Ro=None, po=None, gap=0.0):
    """Fingertip chart pose with the Gauss frames in contact relation: L_o^T L_f = A_psi (object pose
    ``Ro``, ``po``: the identity by default)."""
    Ro = np.eye(3) if Ro is None else Ro
    po = np.zeros(3) if po is None else po
    c, s = math.cos(psi), math.sin(psi)
    A = np.array([[c, -s, 0.0], [-s, -c, 0.0], [0.0, 0.0, -1.0]])  # written out, not handplan's a_psi
    Lo = Ro @ gauss_frame(co, uo)
    Rf = Lo @ A @ gauss_frame(cf, uf).T
    p = po + Ro @ point(co, uo) + gap * Lo[:, 2]
    return Rf, p - Rf @ point(cf, uf)


# --- the surfaces under test ----------------------------------------------------------------------

def _u(rng, box):
    return np.array([rng.uniform(*box[0]), rng.uniform(*box[1])])


# name: (factory, independent chart, sampling box of u)
TIPS = {
    "sphere": (lambda: Sphere(0.4), sphere_chart(0.4), ((-1.2, 1.2), (-PI, PI))),
    "hemisphere": (lambda: Sphere.hemisphere(0.4), sphere_chart(0.4), ((-1.2, 1.2), (0.2, PI - 0.2))),
    "ellipsoid": (lambda: Ellipsoid([0.3, 0.5, 0.4]), ellipsoid_chart(0.3, 0.5, 0.4), ((-1.2, 1.2), (-PI, PI))),
    "generic_ellipsoid": (lambda: GenericSurface(ellipsoid_chart(0.45, 0.3, 0.35), **SPHERE_BOUNDS),
                          ellipsoid_chart(0.45, 0.3, 0.35), ((-1.2, 1.2), (-PI, PI))),
    "plane": (lambda: Plane(), plane_chart, ((-0.5, 0.5), (-0.5, 0.5))),
}

OBJECTS = {
    "sphere": (lambda: Sphere(1.0), sphere_chart(1.0), ((-1.2, 1.2), (-PI, PI))),
    "cylinder": (lambda: Cylinder(0.5, 4.0), cylinder_chart(0.5), ((-PI, PI), (-1.0, 1.0))),
    "ellipsoid": (lambda: Ellipsoid([1.0, 0.7, 0.5]), ellipsoid_chart(1.0, 0.7, 0.5), ((-1.2, 1.2), (-PI, PI))),
    "torus_outer": (lambda: Torus(2.0, 0.6), torus_chart(2.0, 0.6), ((-PI, PI), (-1.0, 1.0))),
    "torus_saddle": (lambda: Torus(2.0, 0.6), torus_chart(2.0, 0.6), ((-PI, PI), (PI - 0.6, PI + 0.6))),
    "plane": (lambda: Plane(), plane_chart, ((-1.0, 1.0), (-1.0, 1.0))),
    "generic_ellipsoid": (lambda: GenericSurface(ellipsoid_chart(0.8, 1.1, 0.6), **SPHERE_BOUNDS),
                          ellipsoid_chart(0.8, 1.1, 0.6), ((-1.2, 1.2), (-PI, PI))),
    "generic_bumpy": (lambda: GenericSurface(bumpy_chart, **SPHERE_BOUNDS), bumpy_chart, ((-1.0, 1.0), (-PI, PI))),
    "generic_bumpy_fd": (lambda: GenericSurface(bumpy_math, **SPHERE_BOUNDS), bumpy_chart, ((-1.0, 1.0), (-PI, PI))),
}

# K_o + R_psi K_f R_psi singular for every contact: flat on flat, a line of curvature zero on both.
SINGULAR = {("plane", "plane"), ("cylinder", "plane")}  # (object, tip)

TWISTS = ("general", "rolling", "slip_spin")


def random_twists(rng, kind, Lo, p, pf):
    """Twists (w_o, v_o, w_f, v_f) of the object (origin at 0) and the fingertip (chart origin pf),
    inertial frame, such that the relative velocity at the contact point p has vz = 0:

    - general: random w and v;
    - rolling: v = 0, wz = 0;
    - slip_spin: (wx, wy) = 0, random (vx, vy) and wz.
    """
    wo, vo = rng.normal(size=3), rng.normal(size=3)
    vop = vo + np.cross(wo, p)  # velocity of the object's material point at the contact
    if kind == "general":
        wf, vf = rng.normal(size=3), rng.normal(size=3)
        vfp = vf + np.cross(wf, p - pf)
        n = Lo[:, 2]
        vf = vf + n * (n @ (vop - vfp))  # remove the normal relative velocity
    else:
        if kind == "rolling":
            w_rel, v_rel = Lo @ np.array([*rng.normal(size=2), 0.0]), np.zeros(3)
        else:
            w_rel, v_rel = Lo @ np.array([0.0, 0.0, rng.normal()]), Lo @ np.array([*rng.normal(size=2), 0.0])
        wf = wo - w_rel
        vf = (vop - v_rel) - np.cross(wf, p - pf)
    return wo, vo, wf, vf


def moved(R, p, w, v, t):
    """Pose after moving for time t with constant angular velocity w and origin velocity v."""
    return Rotation.from_rotvec(t * w).as_matrix() @ R, p + t * v


def wrap(a):
    return (a + PI) % (2 * PI) - PI


def check_recipe(obj, co, tip, cf, uo, uf, psi, kind, rng, Ro0=None, po0=None):
    Ro0 = np.eye(3) if Ro0 is None else Ro0
    po0 = np.zeros(3) if po0 is None else po0
    Rf0, pf0 = contact_pose(co, cf, uo, uf, psi, Ro0, po0)
    # sanity of the construction: the reference solve returns the chosen coordinates at t = 0
    u0 = geometric_solve(co, cf, Ro0, po0, Rf0, pf0, np.concatenate((uo, uf)))
    np.testing.assert_allclose(np.concatenate((u0[0], u0[1])), np.concatenate((uo, uf)), atol=1e-12)
    assert wrap(u0[2] - psi) == pytest.approx(0.0, abs=1e-12) and abs(u0[3]) < 1e-12

    Lo = Ro0 @ gauss_frame(co, uo)
    p = po0 + Ro0 @ point(co, uo)
    wo, vo, wf, vf = random_twists(rng, kind, Lo, p - po0, pf0 - po0)
    # relative velocity at the contact, from the definition
    v_obj = vo + np.cross(wo, p - po0)
    v_fin = vf + np.cross(wf, p - pf0)
    v, w = Lo.T @ (v_obj - v_fin), Lo.T @ (wo - wf)
    assert abs(v[2]) < 1e-13
    if kind == "rolling":
        assert np.allclose(v, 0, atol=1e-13) and abs(w[2]) < 1e-13
    if kind == "slip_spin":
        assert np.allclose(w[:2], 0, atol=1e-13)
    v_h, w_h = relative_velocity(Lo, v_obj, v_fin, wo, wf)
    np.testing.assert_allclose(v_h, v, atol=1e-14)
    np.testing.assert_allclose(w_h, w, atol=1e-14)

    rates = montana_rates(obj.at(uo), tip.at(uf), psi, v, w)
    m = np.concatenate((rates.du_object, rates.du_finger, [rates.dpsi]))

    def state(t):
        Ro, po = moved(Ro0, po0, wo, vo, t)
        Rf, pf = moved(Rf0, pf0, wf, vf, t)
        a, b, ps, gap = geometric_solve(co, cf, Ro, po, Rf, pf, np.concatenate((uo, uf)))
        assert abs(gap) < 1e-7, "vz = 0 must keep the contact to first order"
        return np.concatenate((a, b, [ps]))

    plus, minus = state(DT), state(-DT)
    diff = plus - minus
    diff[4] = wrap(diff[4])
    fd = diff / (2 * DT)
    scale = np.linalg.norm(m)
    assert scale > 1e-3
    err = np.max(np.abs(fd - m))
    assert err <= RTOL * scale, (f"Montana vs finite differences: max error {err:.3g}, relative "
                                 f"{err / scale:.3g}\nmontana {m}\nfinite  {fd}")


def _rng(*names):
    return np.random.default_rng(zlib.crc32("/".join(names).encode()))


@pytest.mark.parametrize("kind", TWISTS)
@pytest.mark.parametrize("obj_name", sorted(OBJECTS))
@pytest.mark.parametrize("tip_name", sorted(TIPS))
def test_montana_matches_finite_differences(tip_name, obj_name, kind):
    make_tip, cf, box_f = TIPS[tip_name]
    make_obj, co, box_o = OBJECTS[obj_name]
    tip, obj = make_tip(), make_obj()
    rng = _rng(tip_name, obj_name, kind)
    uo, uf, psi = _u(rng, box_o), _u(rng, box_f), rng.uniform(-PI, PI)
    if (obj_name, tip_name) in SINGULAR:
        v, w = np.array([*rng.normal(size=2), 0.0]), rng.normal(size=3)
        with pytest.raises(SingularContactError, match=r"contact 1 \(finger II\): the relative curvature form "
                                                       r"K_o \+ R_psi K_f R_psi is singular") as err:
            montana_rates(obj.at(uo), tip.at(uf), psi, v, w, contact=1, finger="finger II")
        assert err.value.contact == 1 and err.value.finger == "finger II"
        return
    check_recipe(obj, co, tip, cf, uo, uf, psi, kind, rng)


@pytest.mark.parametrize("kind", TWISTS)
def test_montana_paper_scale_cylinder_and_moving_object(kind):
    """The paper's sizes (cylinder R = 0.0273 m, tip 0.01 m), the object not at identity."""
    obj, co = Cylinder(0.0273, 0.15), cylinder_chart(0.0273)
    tip, cf = Sphere.hemisphere(0.01), sphere_chart(0.01)
    rng = _rng("paper", kind)
    Ro = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    po = rng.normal(size=3) * 0.05
    for _ in range(3):
        uo = np.array([rng.uniform(-PI, PI), rng.uniform(-0.07, 0.07)])
        uf = np.array([rng.uniform(-1.0, 1.0), rng.uniform(0.3, PI - 0.3)])
        check_recipe(obj, co, tip, cf, uo, uf, rng.uniform(-PI, PI), kind, rng, Ro, po)


@pytest.mark.parametrize("kind", TWISTS)
def test_montana_crossed_cylinders(kind):
    """A cylindrical fingertip on a cylinder: invertible only when the axes cross (psi away from 0, pi)."""
    obj, co = Cylinder(0.5, 4.0), cylinder_chart(0.5)
    tip, cf = Cylinder(0.3, 2.0), cylinder_chart(0.3)
    rng = _rng("crossed", kind)
    uo, uf = np.array([0.4, 0.3]), np.array([-0.2, 0.1])
    check_recipe(obj, co, tip, cf, uo, uf, PI / 2 + rng.uniform(-0.6, 0.6), kind, rng)
    for psi in (0.0, PI):  # parallel axes: a line contact
        with pytest.raises(SingularContactError, match="^contact 0: .*singular"):
            montana_rates(obj.at(uo), tip.at(uf), psi, np.zeros(3), np.ones(3), contact=0)


def test_concave_saddle_as_curved_as_the_tip_is_singular():
    """Inner equator of a torus (curvature -1/(R - r) around the axis) against a sphere of radius R - r."""
    R, r = 2.0, 0.6
    obj, tip = Torus(R, r), Sphere(R - r)
    for psi in (0.0, 0.7, -2.0):
        with pytest.raises(SingularContactError, match=r"^contact 2 \(finger III\): .*singular") as err:
            relative_curvature(obj.at((0.3, PI)), tip.at((0.1, 0.2)), psi, contact=2, finger="finger III")
        assert err.value.contact == 2
        with pytest.raises(SingularContactError, match=r"contact 2"):
            montana_rates(obj.at((0.3, PI)), tip.at((0.1, 0.2)), psi, np.zeros(3), np.ones(3), contact=2)
    # a slightly smaller tip is fine
    relative_curvature(obj.at((0.3, PI)), Sphere(R - r - 0.2).at((0.1, 0.2)), 0.7)


def test_singular_without_a_contact_index():
    with pytest.raises(SingularContactError, match=r"^the contact: the relative curvature form"):
        montana_rates(Plane().at((0, 0)), Plane().at((0, 0)), 0.3, np.zeros(3), np.ones(3))


# --- frames and helpers ---------------------------------------------------------------------------

def test_a_psi_and_contact_angle():
    rng = np.random.default_rng(11)
    for psi in rng.uniform(-PI, PI, size=8):
        A = a_psi(psi)
        np.testing.assert_allclose(A, A.T, atol=0)
        np.testing.assert_allclose(A @ A, np.eye(3), atol=1e-15)
        assert np.linalg.det(A) == pytest.approx(1.0, abs=1e-15)
        np.testing.assert_allclose(r_psi(psi), A[:2, :2], atol=0)
        Lo = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
        Lf = Lo @ A
        np.testing.assert_allclose(Lf[:, 2], -Lo[:, 2], atol=1e-15)  # z_f = -z_o
        np.testing.assert_allclose(Lo.T @ Lf[:, 0], [math.cos(psi), -math.sin(psi), 0.0], atol=1e-15)
        assert contact_angle(Lo, Lf) == pytest.approx(psi, abs=1e-14)


def test_finger_chart_pose_matches_the_contact_relation():
    rng = np.random.default_rng(12)
    obj, co = Ellipsoid([1.0, 0.7, 0.5]), ellipsoid_chart(1.0, 0.7, 0.5)
    tip, cf = Sphere.hemisphere(0.4), sphere_chart(0.4)
    for _ in range(5):
        Ro = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
        po = rng.normal(size=3)
        uo, uf, psi = _u(rng, OBJECTS["ellipsoid"][2]), _u(rng, TIPS["hemisphere"][2]), rng.uniform(-PI, PI)
        R, p = finger_chart_pose(Ro, po, obj.at(uo), tip.at(uf), psi)
        R_ref, p_ref = contact_pose(co, cf, uo, uf, psi, Ro, po)
        np.testing.assert_allclose(R, R_ref, atol=1e-13)
        np.testing.assert_allclose(p, p_ref, atol=1e-13)


# --- handplan's geometric contact solve against the construction ------------------------------------

SOLVE_CASES = [
    ("cylinder", "hemisphere"), ("ellipsoid", "ellipsoid"), ("torus_saddle", "sphere"), ("torus_outer", "hemisphere"),
    ("sphere", "generic_ellipsoid"), ("generic_bumpy", "hemisphere"), ("plane", "ellipsoid"),
]


@pytest.mark.parametrize("obj_name, tip_name", SOLVE_CASES)
@pytest.mark.parametrize("gap", [0.0, 0.02, -0.05])
def test_solve_contact_recovers_the_constructed_contact(obj_name, tip_name, gap):
    make_obj, co, box_o = OBJECTS[obj_name]
    make_tip, cf, box_f = TIPS[tip_name]
    obj, tip = make_obj(), make_tip()
    rng = _rng("solve", obj_name, tip_name, str(gap))
    Ro = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    po = rng.normal(size=3)
    uo, uf, psi = _u(rng, box_o), _u(rng, box_f), rng.uniform(-PI, PI)
    Rf, pf = contact_pose(co, cf, uo, uf, psi, Ro, po, gap=gap)
    # start near the answer (the default guess is tested on the paper hand in test_hand.py)
    guess = (uo + rng.uniform(-0.05, 0.05, 2), uf + rng.uniform(-0.05, 0.05, 2))
    g = solve_contact(obj, Ro, po, tip, Rf, pf, guess=guess)
    np.testing.assert_allclose(obj.point(g.contact.u_object), point(co, uo), atol=1e-12)
    np.testing.assert_allclose(tip.point(g.contact.u_finger), point(cf, uf), atol=1e-12)
    assert wrap(g.contact.psi - psi) == pytest.approx(0.0, abs=1e-10)
    assert g.contact.gap == pytest.approx(gap, abs=1e-12)
    np.testing.assert_allclose(g.frame, Ro @ gauss_frame(co, uo), atol=1e-10)
    np.testing.assert_allclose(g.point, po + Ro @ point(co, uo), atol=1e-12)
    # and the independent solve agrees from the same start
    ref = geometric_solve(co, cf, Ro, po, Rf, pf, np.concatenate(guess))
    np.testing.assert_allclose(np.concatenate(ref[:2]), np.concatenate((g.contact.u_object, g.contact.u_finger)),
                               atol=1e-10)


def test_solve_contact_default_guess_sphere_on_sphere():
    """Default initial guess (from ``project``), including a tip centre inside the object."""
    obj, co = Sphere(1.0), sphere_chart(1.0)
    tip, cf = Sphere.hemisphere(0.3), sphere_chart(0.3)
    uo, uf, psi = np.array([0.3, -0.8]), np.array([0.2, 1.4]), 0.9
    for gap in (0.1, 0.0, -0.2, -0.45):  # -0.45: the tip's centre is 0.15 inside the object
        Rf, pf = contact_pose(co, cf, uo, uf, psi, gap=gap)
        g = solve_contact(obj, np.eye(3), np.zeros(3), tip, Rf, pf)
        np.testing.assert_allclose(g.contact.u_object, uo, atol=1e-10)
        np.testing.assert_allclose(g.contact.u_finger, uf, atol=1e-10)
        assert g.contact.gap == pytest.approx(gap, abs=1e-12)


# --- a sphere rolling on a plane ------------------------------------------------------------------

def test_sphere_rolling_on_a_plane_integrates_to_the_analytic_path():
    """Integrate Montana's equations for a sphere (the fingertip) rolling without slip on a fixed plane
    (the object) with angular velocity omega about a horizontal axis: the contact moves r omega t on
    the plane, along a straight line, and by the angle omega t along a great circle of the sphere."""
    r, omega, T = 0.3, 1.7, 1.0
    gamma = 0.6  # horizontal rotation axis (cos gamma, sin gamma, 0)
    axis = np.array([math.cos(gamma), math.sin(gamma), 0.0])
    plane, sphere, cs = Plane(), Sphere(r), sphere_chart(r)
    uo0, uf0, psi0 = np.array([0.1, -0.2]), np.array([0.35, 0.8]), 0.4
    Rf0, pf0 = contact_pose(plane_chart, cs, uo0, uf0, psi0)
    np.testing.assert_allclose(pf0, [0.1, -0.2, r], atol=1e-15)  # the sphere sits on the plane

    # object (plane) at rest, fingertip angular velocity omega * axis, no slip: v = 0, w = -omega axis
    # expressed in L_o = identity (the plane's Gauss frame is the same everywhere)
    w = -omega * axis

    def rhs(t, y):
        rates = montana_rates(plane.at(y[:2]), sphere.at(y[2:4]), y[4], np.zeros(3), w)
        return np.concatenate((rates.du_object, rates.du_finger, [rates.dpsi]))

    def near_pole(t, y):  # the analytic path stays away from the poles; stop (and fail) if not
        return math.cos(y[2]) - 0.2

    near_pole.terminal = True
    times = np.linspace(0.0, T, 6)
    sol = solve_ivp(rhs, (0.0, T), np.concatenate((uo0, uf0, [psi0])), method="DOP853", rtol=1e-12,
                    atol=1e-13, t_eval=times, events=near_pole)
    assert sol.status == 0, f"integration stopped at t = {sol.t[-1]:.3g}: {sol.message}"
    direction = np.cross(axis, [0.0, 0.0, 1.0])[:2]  # the centre's velocity is omega axis x (r z)
    for k, t in enumerate(times):
        uo, uf, psi = sol.y[:2, k], sol.y[2:4, k], sol.y[4, k]
        # on the plane: a straight line of length r omega t
        np.testing.assert_allclose(uo, uo0 + r * omega * t * direction, atol=1e-9)
        assert np.linalg.norm(uo - uo0) == pytest.approx(r * omega * t, abs=1e-9)
        # on the sphere: the body-frame contact point is Rf(t)^T (-r z), Rf(t) = Rot(axis, omega t) Rf0
        Rf = Rotation.from_rotvec(omega * t * axis).as_matrix() @ Rf0
        p_body = Rf.T @ np.array([0.0, 0.0, -r])
        np.testing.assert_allclose(point(cs, uf), p_body, atol=1e-9)
        p0 = point(cs, uf0)
        angle = math.acos(max(-1.0, min(1.0, point(cs, uf) @ p0 / r**2)))
        assert angle == pytest.approx(omega * t, abs=1e-8)
        # the great circle: the path stays in the plane through the centre normal to the body axis
        assert (Rf0.T @ axis) @ point(cs, uf) == pytest.approx(0.0, abs=1e-9)
        # the contact angle read from the frames
        Lf = Rf @ gauss_frame(cs, uf)
        assert wrap(psi - psi_from_frames(np.eye(3), Lf)) == pytest.approx(0.0, abs=1e-8)
    assert omega * T > 1.0  # a finite motion, not a linearisation
