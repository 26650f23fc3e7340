"""Surfaces: closed-form geometry of every built-in chart against independent references.

References used here, none computed by handplan itself:

- the charts written out again below (NumPy, complex-safe) from ``docs/conventions.md`` and the
  docstrings, differentiated by the complex step;
- a :class:`GenericSurface` built from the same chart function (``M, K, T``, frame, point agree to
  ~1e-8 relative);
- analytic values: sphere ``M = diag(r, r cos a)``, ``K = I/r``, ``T = (0, -tan a/r)``; cylinder
  ``M = diag(R, 1)``, ``K = diag(1/R, 0)``, ``T = 0``; torus principal curvatures ``cos(theta)/(R + r
  cos(theta))`` and ``1/r``; ellipsoid Gaussian and mean curvature from the implicit equation; plane zeros.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from handplan.exceptions import SurfaceDomainError, SurfaceError
from handplan.geometry.surfaces import (
    Cylinder,
    Ellipsoid,
    GenericSurface,
    Plane,
    Sphere,
    Torus,
    geometry_from_derivatives,
)

INF = math.inf
PI = math.pi


# --- independent charts (complex-safe: only NumPy ufuncs) ---------------------------------------------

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


def cs_tangents(f, u):
    """[c_u1 c_u2] by the complex step."""
    u = np.asarray(u, dtype=float)
    h = 1e-30
    return np.column_stack([np.imag(f(u + 1j * h * e)) / h for e in np.eye(2)])


def cs_second(f, u, h=1e-5):
    """c_uu[:, i, j] by central differences (step h) of complex-step tangents."""
    u = np.asarray(u, dtype=float)
    out = np.empty((3, 2, 2))
    for j in range(2):
        e = np.eye(2)[j] * h
        out[:, :, j] = (cs_tangents(f, u + e) - cs_tangents(f, u - e)) / (2 * h)
    return out


# (name, builtin, chart, generic-surface kwargs, sampler of u)
CASES = {
    "sphere": (lambda: Sphere(0.7), sphere_chart(0.7),
               dict(bounds=((-PI / 2, PI / 2), (-PI, PI)), open_bounds=((True, True), (False, False))),
               lambda rng: np.array([rng.uniform(-1.3, 1.3), rng.uniform(-PI, PI)])),
    "sphere_paper_scale": (lambda: Sphere.hemisphere(0.01), sphere_chart(0.01),
                           dict(bounds=((-PI / 2, PI / 2), (0, PI)), open_bounds=((True, True), (False, False))),
                           lambda rng: np.array([rng.uniform(-1.3, 1.3), rng.uniform(0.05, PI - 0.05)])),
    "ellipsoid": (lambda: Ellipsoid([1.0, 0.6, 0.35]), ellipsoid_chart(1.0, 0.6, 0.35),
                  dict(bounds=((-PI / 2, PI / 2), (-PI, PI)), open_bounds=((True, True), (False, False))),
                  lambda rng: np.array([rng.uniform(-1.3, 1.3), rng.uniform(-PI, PI)])),
    "cylinder": (lambda: Cylinder(0.0273, 0.15), cylinder_chart(0.0273),
                 dict(bounds=((-INF, INF), (-0.075, 0.075)), scale=(1.0, 0.0273)),
                 lambda rng: np.array([rng.uniform(-4, 4), rng.uniform(-0.07, 0.07)])),
    "torus": (lambda: Torus(2.0, 0.6), torus_chart(2.0, 0.6),
              dict(bounds=((-PI, PI), (-PI, PI)), interior_point=None),
              lambda rng: np.array([rng.uniform(-PI, PI), rng.uniform(-PI, PI)])),
    "plane": (lambda: Plane(), plane_chart,
              dict(bounds=((-INF, INF), (-INF, INF)), interior_point=(0.0, 0.0, -1.0)),
              lambda rng: rng.uniform(-2, 2, size=2)),
}


def assert_close(a, b, rel, scale, what=""):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    err = np.max(np.abs(a - b))
    assert err <= rel * scale, f"{what}: |difference| {err:.3g} > {rel:g} * {scale:.3g}\n{a}\n{b}"


@pytest.mark.parametrize("name", sorted(CASES))
def test_builtin_chart_and_derivatives_match_independent_chart(name):
    make, chart, _, sample = CASES[name]
    surf = make()
    rng = np.random.default_rng(1)
    for _ in range(5):
        u = sample(rng)
        c, c_u, c_uu = surf.derivatives(u)
        size = np.max(np.abs(cs_tangents(chart, u)))
        assert_close(c, chart(u), 1e-14, max(np.max(np.abs(chart(u))), size), f"{name} point")
        assert_close(surf.point(u), chart(u), 1e-14, max(np.max(np.abs(chart(u))), size), f"{name} point()")
        assert_close(c_u, cs_tangents(chart, u), 1e-13, size, f"{name} c_u")
        assert_close(c_uu, cs_second(chart, u), 1e-8, size, f"{name} c_uu")


@pytest.mark.parametrize("name", sorted(CASES))
def test_builtin_matches_generic_surface(name):
    make, chart, kwargs, sample = CASES[name]
    surf = make()
    gen = GenericSurface(chart, **kwargs)
    rng = np.random.default_rng(2)
    for _ in range(5):
        u = sample(rng)
        a, b = surf.at(u), gen.at(u)
        L = np.max(np.abs(a.M))  # length scale of the chart
        kappa = max(np.max(np.abs(a.K)), 1.0 / L)
        assert_close(a.point, b.point, 1e-12, L, f"{name} point")
        assert_close(a.frame, b.frame, 1e-10, 1.0, f"{name} frame")
        assert_close(a.c_u, b.c_u, 1e-10, L, f"{name} c_u")
        assert_close(a.M, b.M, 1e-10, L, f"{name} M")
        assert_close(a.n_u, b.n_u, 1e-8, 1.0, f"{name} n_u")
        assert_close(a.K, b.K, 1e-8, kappa, f"{name} K")
        assert_close(a.T, b.T, 1e-8, max(np.max(np.abs(a.T)), kappa), f"{name} T")


def test_gauss_frame_is_right_handed_and_normal_points_out():
    rng = np.random.default_rng(3)
    inside = {"sphere": lambda p: np.zeros(3), "sphere_paper_scale": lambda p: np.zeros(3),
              "ellipsoid": lambda p: np.zeros(3), "cylinder": lambda p: np.array([p[0], 0.0, 0.0]),
              "torus": lambda p: 2.0 * np.array([p[0], p[1], 0.0]) / math.hypot(p[0], p[1]),
              "plane": lambda p: p - np.array([0.0, 0.0, 1.0])}
    for name, (make, _chart, _, sample) in CASES.items():
        surf = make()
        for _ in range(5):
            g = surf.at(sample(rng))
            F = g.frame
            np.testing.assert_allclose(F.T @ F, np.eye(3), atol=1e-13)
            assert np.linalg.det(F) == pytest.approx(1.0, abs=1e-13)
            # x along c_u1, n along c_u1 x c_u2 and pointing away from the body's interior
            assert F[:, 0] @ g.c_u[:, 0] == pytest.approx(np.linalg.norm(g.c_u[:, 0]), rel=1e-13)
            N = np.cross(g.c_u[:, 0], g.c_u[:, 1])
            assert F[:, 2] @ N == pytest.approx(np.linalg.norm(N), rel=1e-13)
            assert F[:, 2] @ (g.point - inside[name](g.point)) > 0, name
            # K is symmetric (the Weingarten map is self-adjoint in the orthonormal frame)
            np.testing.assert_allclose(g.K, g.K.T, atol=1e-12 * max(1.0, np.abs(g.K).max()))


# --- analytic reference values --------------------------------------------------------------------

@pytest.mark.parametrize("r", [0.01, 0.7, 3.0])
def test_sphere_reference_values(r):
    s = Sphere(r)
    rng = np.random.default_rng(4)
    for _ in range(6):
        a, b = rng.uniform(-1.4, 1.4), rng.uniform(-PI, PI)
        g = s.at((a, b))
        np.testing.assert_allclose(g.point, r * np.array([math.cos(a) * math.cos(b), -math.cos(a) * math.sin(b),
                                                          math.sin(a)]), rtol=0, atol=1e-15 * r)
        np.testing.assert_allclose(g.frame[:, 2], g.point / r, atol=1e-14)  # outward radial normal
        np.testing.assert_allclose(g.M, np.diag([r, r * math.cos(a)]), rtol=0, atol=1e-14 * r)
        np.testing.assert_allclose(g.K, np.eye(2) / r, rtol=0, atol=1e-12 / r)
        np.testing.assert_allclose(g.T, [0.0, -math.tan(a) / r], rtol=0, atol=1e-12 * (1 + abs(math.tan(a))) / r)


def test_hemisphere_distal_point_and_values():
    h = Sphere.hemisphere(0.01)
    g = h.at((0.0, PI / 2))
    np.testing.assert_allclose(g.point, [0.0, -0.01, 0.0], atol=1e-17)  # the chart's -y axis
    np.testing.assert_allclose(g.frame[:, 2], [0.0, -1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(g.K, np.eye(2) / 0.01, rtol=1e-13)
    # the rim is part of the hemisphere (closed bounds)
    h.at((0.3, 0.0))
    h.at((-0.3, PI))


@pytest.mark.parametrize("R", [0.0273, 1.5])
def test_cylinder_reference_values(R):
    c = Cylinder(R, 0.15)
    for eta in np.linspace(-PI, PI, 7):
        for xi in (-0.075, 0.0, 0.03):
            g = c.at((eta, xi))
            np.testing.assert_allclose(g.point, [xi, -R * math.sin(eta), R * math.cos(eta)], atol=1e-15)
            np.testing.assert_allclose(g.M, np.diag([R, 1.0]), atol=1e-15)
            np.testing.assert_allclose(g.K, np.diag([1.0 / R, 0.0]), atol=1e-12 / R)
            np.testing.assert_allclose(g.T, [0.0, 0.0], atol=1e-15)
            np.testing.assert_allclose(g.frame[:, 1], [1.0, 0.0, 0.0], atol=1e-15)  # y along the axis
    np.testing.assert_allclose(c.at((0.0, 0.0)).frame[:, 2], [0, 0, 1], atol=1e-15)  # eta = 0: body +z
    np.testing.assert_allclose(c.at((PI, 0.0)).frame[:, 2], [0, 0, -1], atol=1e-15)  # eta = pi: body -z


def test_torus_principal_curvatures_and_torsion():
    R, r = 2.0, 0.6
    t = Torus(R, r)
    for phi in (-2.0, 0.3, 1.9):
        for th in np.linspace(-PI, PI, 9):
            g = t.at((phi, th))
            rho = R + r * math.cos(th)
            np.testing.assert_allclose(g.M, np.diag([rho, r]), atol=1e-14)
            np.testing.assert_allclose(g.K, np.diag([math.cos(th) / rho, 1.0 / r]), atol=1e-13)
            np.testing.assert_allclose(np.sort(np.linalg.eigvalsh(g.K)),
                                       np.sort([math.cos(th) / rho, 1.0 / r]), atol=1e-13)
            # torsion form: geodesic curvature of the parallels (circles of radius rho at height r sin th)
            np.testing.assert_allclose(g.T, [math.sin(th) / rho, 0.0], atol=1e-13)
    # the inner half is a saddle: negative Gaussian curvature
    assert np.linalg.det(t.at((0.0, PI)).K) == pytest.approx(-1.0 / (R - r) / r, rel=1e-12)


def test_plane_zeros():
    p = Plane()
    g = p.at((0.3, -1.2))
    np.testing.assert_array_equal(g.point, [0.3, -1.2, 0.0])
    np.testing.assert_array_equal(g.frame, np.eye(3))
    np.testing.assert_array_equal(g.M, np.eye(2))
    np.testing.assert_array_equal(g.K, np.zeros((2, 2)))
    np.testing.assert_array_equal(g.T, np.zeros(2))


def test_ellipsoid_non_orthogonal_chart_curvatures():
    A, B, C = 1.0, 0.6, 0.35
    e = Ellipsoid([A, B, C])
    rng = np.random.default_rng(5)
    for _ in range(8):
        u = np.array([rng.uniform(-1.3, 1.3), rng.uniform(-PI, PI)])
        g = e.at(u)
        x, y, z = g.point
        # implicit surface F = g(p) . p - 1 with gradient 2 g, Hessian 2 D
        grad = np.array([x / A**2, y / B**2, z / C**2])
        D = np.diag([1 / A**2, 1 / B**2, 1 / C**2])
        h = np.linalg.norm(grad)
        gauss = 1.0 / ((A * B * C) ** 2 * h**4)
        mean = (h**2 * np.trace(D) - grad @ D @ grad) / (2 * h**3)  # positive with the outward normal
        assert np.linalg.det(g.K) == pytest.approx(gauss, rel=1e-11)
        assert 0.5 * np.trace(g.K) == pytest.approx(mean, rel=1e-11)
        # outward normal = gradient of the implicit function
        np.testing.assert_allclose(g.frame[:, 2], grad / np.linalg.norm(grad), atol=1e-13)
    # the chart is not orthogonal: M has an off-diagonal term (M is upper triangular by construction)
    g = e.at((0.5, 0.7))
    assert abs(g.M[0, 1]) > 0.05
    assert g.M[1, 0] == pytest.approx(0.0, abs=1e-15)
    np.testing.assert_allclose(g.M, g.frame[:, :2].T @ g.c_u, atol=1e-15)


def test_builtin_project_finds_the_point():
    """``project`` is only an initial guess: exact for the sphere, cylinder, torus and plane, close for
    the ellipsoid (it scales the point by the semi-axes)."""
    rng = np.random.default_rng(6)
    for name, (make, _chart, _, sample) in CASES.items():
        surf = make()
        L = np.max(np.abs(surf.at(sample(rng)).M))
        for _ in range(4):
            u = sample(rng)
            g = surf.at(u)
            p = g.point + 0.01 * L * g.frame[:, 2]  # just outside, along the normal
            atol = 0.02 * L if name == "ellipsoid" else 1e-12 * max(L, 1.0)
            np.testing.assert_allclose(surf.point(surf.project(p)), g.point, atol=atol, err_msg=name)


# --- GenericSurface -------------------------------------------------------------------------------

def _math_ellipsoid(A, B, C):
    """Same chart as ellipsoid_chart, but with math.* functions on Python numbers: rejects complex
    input (math.cos(complex) raises TypeError)."""
    def f(u):
        a, b = np.asarray(u).tolist()
        return [A * math.cos(a) * math.cos(b), -B * math.cos(a) * math.sin(b), C * math.sin(a)]
    return f


def _math_torus(R, r):
    """math.* on NumPy scalars: complex input is silently cast to real (a ComplexWarning), so the
    complex step would give zero tangents."""
    def f(u):
        return np.array([(R + r * math.cos(u[1])) * math.cos(u[0]), (R + r * math.cos(u[1])) * math.sin(u[0]),
                         r * math.sin(u[1])])
    return f


@pytest.mark.parametrize("shape", ["ellipsoid", "torus"])
def test_generic_surface_finite_difference_fallback(shape):
    """A chart that rejects complex input falls back to finite differences, still accurate to ~1e-8."""
    if shape == "ellipsoid":
        f, ref = _math_ellipsoid(1.0, 0.6, 0.35), Ellipsoid([1.0, 0.6, 0.35])
        gen = GenericSurface(f, ((-PI / 2, PI / 2), (-PI, PI)), open_bounds=((True, True), (False, False)))
    else:
        f, ref = _math_torus(2.0, 0.6), Torus(2.0, 0.6)
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # the complex probe must not leak a ComplexWarning
            gen = GenericSurface(f, ((-PI, PI), (-PI, PI)), interior_point=None)
    with pytest.raises(TypeError) if shape == "ellipsoid" else pytest.warns(np.exceptions.ComplexWarning):
        f(np.array([0.1 + 1e-30j, 0.2]))  # really not complex-safe
    calls = []

    def spy(u):
        calls.append(np.iscomplexobj(u))
        return f(u)

    gen.func = spy  # from here on, every evaluation goes through the spy
    rng = np.random.default_rng(7)
    for _ in range(5):
        u = np.array([rng.uniform(-1.2, 1.2), rng.uniform(-PI, PI)])
        a, b = ref.at(u), gen.at(u)
        kappa = np.max(np.abs(a.K))
        assert_close(b.c_u, a.c_u, 1e-10, 1.0, "c_u")
        assert_close(b.frame, a.frame, 1e-10, 1.0, "frame")
        assert_close(b.M, a.M, 1e-10, 1.0, "M")
        assert_close(b.K, a.K, 1e-8, kappa, "K")
        assert_close(b.T, a.T, 1e-8, max(kappa, np.max(np.abs(a.T))), "T")
    assert calls and not any(calls), "the fallback path must not call the chart with complex input"


def test_generic_surface_rejects_non_analytic_complex_step():
    """A chart that accepts complex input but is not complex-analytic (np.linalg.norm) must not be
    differentiated by the complex step (it would silently return K = 0 for this sphere patch)."""
    r = 0.7

    def patch(u):
        v = np.array([1.0 + 0 * u[0], u[0], u[1]])
        return r * v / np.linalg.norm(v)

    gen = GenericSurface(patch, ((-0.8, 0.8), (-0.8, 0.8)))
    for u in ([0.2, -0.3], [0.0, 0.0], [-0.6, 0.5]):
        g = gen.at(u)
        np.testing.assert_allclose(g.K, np.eye(2) / r, atol=1e-8 / r)
        np.testing.assert_allclose(g.frame[:, 2], g.point / r, atol=1e-10)


def test_generic_bumpy_surface_against_second_fundamental_form():
    """A bumpy star-shaped chart: K from the classical second fundamental form computed here."""
    def bumpy(u):
        rho = 1.0 + 0.1 * np.sin(2 * u[0]) * np.cos(3 * u[1])
        return rho * np.array([np.cos(u[0]) * np.cos(u[1]), -np.cos(u[0]) * np.sin(u[1]), np.sin(u[0])])

    gen = GenericSurface(bumpy, ((-PI / 2, PI / 2), (-PI, PI)), open_bounds=((True, True), (False, False)))
    rng = np.random.default_rng(8)
    for _ in range(6):
        u = np.array([rng.uniform(-1.2, 1.2), rng.uniform(-PI, PI)])
        g = gen.at(u)
        cu, cuu = cs_tangents(bumpy, u), cs_second(bumpy, u, h=1e-4)
        n = np.cross(cu[:, 0], cu[:, 1])
        n /= np.linalg.norm(n)
        G = cu.T @ cu  # first fundamental form
        II = np.array([[cuu[:, i, j] @ n for j in range(2)] for i in range(2)])
        # Weingarten equations: n_u = c_u W with W = -G^-1 II, so K = [x y]^T n_u M^-1 = M W M^-1
        W = np.linalg.solve(G, -II)
        np.testing.assert_allclose(g.K, g.M @ W @ np.linalg.inv(g.M), rtol=0, atol=1e-7)
        np.testing.assert_allclose(g.M.T @ g.M, G, rtol=1e-12, atol=1e-13)


# --- errors ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("u", [(PI / 2, 0.3), (-PI / 2, 1.0), (1.7, 0.0)])
def test_sphere_pole_is_outside_the_domain(u):
    with pytest.raises(SurfaceDomainError, match=r"sphere: alpha = .* the chart's domain") as err:
        Sphere(0.5).at(u)
    assert err.value.surface == "sphere"
    np.testing.assert_array_equal(err.value.u, u)


def test_domain_error_names_the_contact():
    with pytest.raises(SurfaceDomainError, match=r"^contact 2: sphere: alpha") as err:
        Sphere(0.5).at((PI / 2, 0.0), contact=2)
    assert err.value.contact == 2


@pytest.mark.parametrize("xi", [0.0751, -0.08, 1.0])
def test_cylinder_beyond_its_caps(xi):
    with pytest.raises(SurfaceDomainError, match=r"cylinder: xi = .* (above|below) the chart's domain"):
        Cylinder(0.0273, 0.15).at((0.3, xi))
    Cylinder(0.0273, 0.15).at((0.3, math.copysign(0.075, xi)))  # the rim itself is on the surface


@pytest.mark.parametrize("beta, side", [(-1e-3, "below"), (PI + 1e-3, "above"), (-2.0, "below")])
def test_hemisphere_rim(beta, side):
    with pytest.raises(SurfaceDomainError, match=rf"hemisphere: beta = .* is {side} the chart's domain"):
        Sphere.hemisphere(0.01).at((0.2, beta))


def test_non_finite_coordinates():
    with pytest.raises(SurfaceDomainError, match="2 finite numbers"):
        Sphere(1.0).at((math.nan, 0.0))


def test_plane_with_size_domain():
    p = Plane((0.2, 0.1))
    p.at((0.1, -0.05))
    with pytest.raises(SurfaceDomainError, match=r"plane: y = .* above"):
        p.at((0.0, 0.06))


def test_singular_chart_point_is_a_domain_error():
    c, c_u, c_uu = Sphere(1.0).derivatives(np.array([PI / 2, 0.0]))
    c_u[:, 1] = 0.0  # exactly degenerate: c_u2 = 0 at the pole
    with pytest.raises(SurfaceDomainError, match="chart is singular"):
        geometry_from_derivatives(np.array([PI / 2, 0.0]), c, c_u, c_uu)


def test_generic_surface_with_inward_normal_is_rejected():
    f = sphere_chart(1.0)

    def swapped(u):  # (beta, alpha): c_u1 x c_u2 points into the sphere
        return f(np.array([u[1], u[0]]))

    with pytest.raises(SurfaceError, match=r"normal .* points into the body .* swap u1 and u2"):
        GenericSurface(swapped, ((-PI, PI), (-PI / 2, PI / 2)), open_bounds=((False, False), (True, True)))
    # the same chart with the right orientation is accepted
    GenericSurface(f, ((-PI / 2, PI / 2), (-PI, PI)), open_bounds=((True, True), (False, False)))


def test_generic_surface_bad_function():
    with pytest.raises(SurfaceError, match="must return 3 finite numbers"):
        GenericSurface(lambda u: np.array([u[0], u[1]]), ((-1, 1), (-1, 1)))
    with pytest.raises(SurfaceError, match="must return 3 finite numbers"):
        GenericSurface(lambda u: np.array([u[0], u[1], np.nan]), ((-1, 1), (-1, 1)))


@pytest.mark.parametrize("make, match", [
    (lambda: Sphere(-1.0), "radius must be a positive"),
    (lambda: Sphere(math.nan), "radius must be a positive"),
    (lambda: Ellipsoid([1.0, 0.0, 1.0]), "semi-axes must be 3 positive"),
    (lambda: Cylinder(0.0, 1.0), "radius must be a positive"),
    (lambda: Cylinder(1.0, -1.0), "length must be a positive"),
    (lambda: Torus(1.0, 1.5), "major radius > minor radius"),
    (lambda: Plane((1.0, 0.0)), "size must be 2 positive"),
])
def test_invalid_shape_parameters(make, match):
    with pytest.raises(SurfaceError, match=match):
        make()
