"""Every objective term, every limit and every contact mode, on step states of the paper's task.

The classes are found by introspection (every ``Objective`` subclass of ``handplan/step/objectives.py``, every
``Limit`` subclass of ``handplan/step/limits.py``, every ``ContactMode`` subclass of
``handplan/step/contact_modes/``), so a new one
is tested as soon as it exists, and fails here until the tables below say how to build it and what to
expect of it:

- a term: ``H`` symmetric and positive semidefinite; its value ``1/2 y'Hy + g'y + offset`` equal to the
  direct formula of ``FORMULAS``, computed here from the state (``v = a - B qdot``, ``w = c - D qdot``);
- a limit: its rows ``(C, l, u)`` (joint-velocity bounds as rows on ``qdot``) met by the known-feasible point
  of ``POINTS`` and broken by each known-infeasible one;
- a mode: an assignment with it, solved by the step core (the split QPs) and by the joint step QP
  (ProxSuite), gives a solution where the mode's law holds, recomputed by ``tests/laws.py`` from the state
  (``MODE_LAWS``): rolling no slip, pure rolling no spin either, sliding slip along ``d`` with friction on
  the cone's edge against it, unloaded no force, relaxed a force in the circumscribed pyramid's cone and a
  value below rolling's and sliding's.

The states are those the planner builds for the paper's task (min-joint-velocity, general modes), captured
from ``StepQP.prepare`` as ``tests/test_step_core.py`` does: the first step (at rest), the acceleration
ramp and the start of sliding. Two additions where the paper's task leaves a law untested: the paper's
cylinder needs all three fingers, so an unloaded contact is tried in the same states with the wrench the
object needs replaced by one the other two give; and its rolling contacts do not spin, so the no-spin law
of pure rolling is tried on the Allegro example (``examples/allegro_sphere.toml``) as well.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from laws import relative_velocity, step_residuals

from handplan.model.catalogue import paper_hand
from handplan.paper import paper_planner
from handplan.step.contact_modes import F_OUT, F_SLIDE, MODE_NAMES, ContactMode, SavedMode, saved_modes
from handplan.step.contact_modes import MODES as MODE_OBJECTS
from handplan.step.joint_qp import PURE_ROLL, RELAXED, ROLL, SLIDE, UNLOADED, StepQP
from handplan.step.limits import (
    GripMarginLimit,
    JointAccelerationLimit,
    JointPositionLimit,
    JointVelocityLimit,
    Limit,
    NormalForceLimit,
)
from handplan.step.objectives import (
    ContactForceCost,
    JointAccelerationCost,
    JointVelocityCost,
    Objective,
    SlipCost,
    SpinCost,
    UserCost,
)
from handplan.step.split import SplitStep

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
STEPS = (0, 12, 20)
RNG_SEED = 13
WEIGHT = 0.37          # the weight every term is built with, unless TERM_ARGS says otherwise
TOL = 1e-9             # the step core's tolerance (test_step_core.py)
JOINT_TOL = 1e-7       # the joint QP's (ProxSuite's acceptance residual, docs/method.md)
RELAXED_FACETS_SPLIT = 64   # the split core's relaxation: a circumscribed pyramid of 64 facets (docs/method.md)


def _subclasses(base) -> list:
    """Every subclass of ``base`` that handplan defines (wherever in the package), loaded by the imports."""
    out, todo = [], list(base.__subclasses__())
    while todo:
        c = todo.pop()
        todo += c.__subclasses__()
        if c.__module__.split(".")[0] == "handplan" and c not in out:
            out.append(c)
    return out


def _public(classes) -> list:
    """The public classes (a private one is a base, checked by test_every_class_is_found)."""
    return sorted((c for c in classes if not c.__name__.startswith("_")), key=lambda c: c.__name__)


def _mode_constants() -> dict:
    """Every contact mode class handplan defines, by name: its code (its index in ``contact_modes.MODES``)."""
    return {c.name: c.code for c in _public(_subclasses(ContactMode))}


TERMS = _public(_subclasses(Objective))
LIMITS = _public(_subclasses(Limit))
MODES = _mode_constants()


def test_every_class_is_found():
    """The discovery sees the classes of today (so that it would see tomorrow's), and a private class is only
    a base of public ones (``_BlockNorm``), never a term or limit left out."""
    assert {JointVelocityCost, ContactForceCost, SlipCost, SpinCost, JointAccelerationCost, UserCost} <= set(TERMS)
    assert {JointPositionLimit, JointVelocityLimit, JointAccelerationLimit, NormalForceLimit,
            GripMarginLimit} <= set(LIMITS)
    assert set(MODES.values()) >= {ROLL, SLIDE, PURE_ROLL, RELAXED, UNLOADED}
    for base in (Objective, Limit):
        for c in _subclasses(base):
            assert not c.__name__.startswith("_") or any(issubclass(p, c) for p in _public(_subclasses(base))), \
                f"{c.__name__} is private and no public class derives from it: make it public, or test it here"


def _record(pl, steps) -> list:
    """The StepStates a planner builds at ``steps`` (captured from ``StepQP.prepare``)."""
    prepare, seen = pl.step_qp.prepare, {}
    pl.step_qp.prepare = lambda st: prepare(seen.setdefault(st.step, st))
    try:
        pl.run(steps=max(steps) + 1)
    finally:
        pl.step_qp.prepare = prepare
    return [seen[s] for s in steps]


@pytest.fixture(scope="module")
def recorded():
    """The planner of the paper's task (its StepQP) and the StepStates it built at STEPS."""
    pl = paper_planner("min-joint-velocity", "general", force_min=0.0)
    return pl, _record(pl, STEPS)


def _physical(st, qdot, F) -> np.ndarray:
    """The physical vector ``y`` of joint velocities and local forces, with the slip and spin they give."""
    v, w = relative_velocity(st, qdot)
    return np.concatenate((qdot, np.ravel(F), v[:, :2].ravel(), w[:, 2]))


def _random_points(st, rng, count=4):
    for _ in range(count):
        qdot = rng.normal(scale=2.0, size=st.n)
        F = rng.normal(size=(st.k, 3))
        yield qdot, F, _physical(st, qdot, F)


# --------------------------------------------------------------------------------------------------
# objective terms

def _user_func(st):
    """A user term: ``(Fn_0 - 1)^2 - 1`` (H = 2 e e', g = -2 e on contact 0's normal force)."""
    H, g = np.zeros((st.ny, st.ny)), np.zeros(st.ny)
    j = st.normal_force_index(0)
    H[j, j], g[j] = 2.0, -2.0
    return H, g


#: Constructor arguments of the terms that need more than ``weight=WEIGHT``.
TERM_ARGS = {UserCost: {"func": _user_func, "weight": WEIGHT, "name": "user-grip"}}


def _slip(st, qdot):
    return relative_velocity(st, qdot)[0][:, :2]


def _spin(st, qdot):
    return relative_velocity(st, qdot)[1][:, 2]


#: Each term's value written from the state and ``(qdot, F)``, without its H and g.
FORMULAS = {
    JointVelocityCost: lambda t, st, qdot, F: t.weight * np.sum(qdot ** 2),
    ContactForceCost: lambda t, st, qdot, F: t.weight * np.sum(F ** 2),
    SlipCost: lambda t, st, qdot, F: t.weight * np.sum(_slip(st, qdot) ** 2),
    SpinCost: lambda t, st, qdot, F: t.weight * np.sum(_spin(st, qdot) ** 2),
    JointAccelerationCost: lambda t, st, qdot, F: t.weight * np.sum(((qdot - st.qdot_prev) / st.dt) ** 2),
    UserCost: lambda t, st, qdot, F: t.weight * ((F[0, 2] - 1.0) ** 2 - 1.0),
}


def _term(cls) -> Objective:
    args = TERM_ARGS.get(cls, {"weight": WEIGHT})
    try:
        return cls(**args)
    except Exception as err:  # noqa: BLE001 - the message says what to do
        pytest.fail(f"{cls.__name__}({args}) cannot be built: declare its arguments in TERM_ARGS ({err!r})")


def _value(term, st, y) -> float:
    H, g = term.cost(st)
    return float(0.5 * y @ H @ y + g @ y + term.offset(st))


@pytest.mark.parametrize("cls", TERMS, ids=lambda c: c.__name__)
def test_term_hessian_is_symmetric_positive_semidefinite(recorded, cls):
    term = _term(cls)
    for st in recorded[1]:
        H, g = term.cost(st)
        assert H.shape == (st.ny, st.ny) and g.shape == (st.ny,)
        scale = max(1.0, float(np.abs(H).max()))
        assert np.abs(H - H.T).max() <= 1e-14 * scale
        assert np.linalg.eigvalsh(0.5 * (H + H.T)).min() >= -1e-12 * scale


@pytest.mark.parametrize("cls", TERMS, ids=lambda c: c.__name__)
def test_term_value_is_its_direct_formula(recorded, cls):
    assert cls in FORMULAS, f"write {cls.__name__}'s value from the state in FORMULAS"
    term, formula = _term(cls), FORMULAS[cls]
    rng = np.random.default_rng(RNG_SEED)
    for st in recorded[1]:
        for qdot, F, y in _random_points(st, rng):
            want = formula(term, st, qdot, F)
            assert _value(term, st, y) == pytest.approx(want, rel=1e-10, abs=1e-12), (cls.__name__, st.step)


class _GrowingJointVelocityCost(JointVelocityCost):
    """A subclass whose Hessian changes from step to step: ``(1 + step) w |qdot|^2``."""

    def cost(self, state):
        H, g = super().cost(state)
        return (1 + state.step) * H, g


FORMULAS[_GrowingJointVelocityCost] = lambda t, st, qdot, F: (1 + st.step) * t.weight * np.sum(qdot ** 2)


@pytest.mark.parametrize("extra", ["user", "subclass", "none"])
def test_the_step_objective_is_the_sum_of_the_formulas(recorded, extra):
    """The step QP's objective (``StepQP.prepare``: ``Hy``, ``gy``, ``offset``), over several states in a row,
    is the sum of every term's formula: what it keeps from step to step (built-in terms) is still right, and a
    subclass that changes a built-in term is asked every step."""
    pl = recorded[0]
    s = pl.settings
    terms = [_term(c) for c in TERMS if c is not UserCost]
    terms += {"user": [_term(UserCost)], "subclass": [_GrowingJointVelocityCost(WEIGHT)], "none": []}[extra]
    sq = StepQP(terms, [], s.mu, s.facets, s.gap_gain)
    rng = np.random.default_rng(RNG_SEED)
    for st in recorded[1] * 2:
        prep = sq.prepare(st)
        for qdot, F, y in _random_points(st, rng, 2):
            want = sum(FORMULAS[type(t)](t, st, qdot, F) for t in terms)
            got = float(0.5 * y @ prep.Hy @ y + prep.gy @ y + prep.offset)
            assert got == pytest.approx(want, rel=1e-10), st.step


def test_the_acceleration_term_sees_the_previous_step(recorded):
    """The recorded states are not all at rest: the joint-acceleration formula is tested off zero."""
    assert np.abs(recorded[1][0].qdot_prev).max() == 0 and np.abs(recorded[1][-1].qdot_prev).max() > 0.1


# --------------------------------------------------------------------------------------------------
# limits

HAND = paper_hand()

#: Constructor arguments of each limit class: one or more variants (scalar and per-joint bounds).
LIMIT_ARGS = {
    JointPositionLimit: [{"lower": HAND.lower, "upper": HAND.upper}],
    JointVelocityLimit: [{"limit": 5.0}, {"limit": np.linspace(3.0, 6.0, HAND.nq)}],
    JointAccelerationLimit: [{"limit": 200.0}, {"limit": np.linspace(100.0, 300.0, HAND.nq)}],
    NormalForceLimit: [{"minimum": 0.3, "maximum": 20.0}, {}],
    GripMarginLimit: [{"margin": 0.1, "facets": 8}, {"margin": 0.05, "facets": 5}],
}


def _sin_beta(mu, facets):
    """Sine of the half-angle between an inscribed pyramid's facet and its axis (docs/method.md, (G))."""
    c = mu * math.cos(math.pi / facets)
    return c / math.sqrt(1 + c * c)


def _limit_vector(lim, st, name):
    """The limit's bound on every joint (a scalar broadcast)."""
    return np.broadcast_to(np.asarray(getattr(lim, name), dtype=float), (st.n,))


def _axis_forces(st, fn):
    F = np.zeros((st.k, 3))
    F[:, 2] = fn
    return F


#: For each limit class: ``feasible(lim, st) -> (qdot, F)`` and a list of infeasible ones, from what the limit
#: means (not from its rows).
POINTS = {
    JointPositionLimit: (
        lambda lim, st: (0.5 * ((lim.lower + lim.upper) / 2 - st.q) / st.dt, _axis_forces(st, 1.0)),
        [lambda lim, st: (np.eye(st.n)[0] * ((lim.upper[0] - st.q[0]) / st.dt + 1.0), _axis_forces(st, 1.0)),
         lambda lim, st: (-np.eye(st.n)[-1] * ((st.q[-1] - lim.lower[-1]) / st.dt + 1.0), _axis_forces(st, 1.0))]),
    JointVelocityLimit: (
        lambda lim, st: (0.99 * _limit_vector(lim, st, "limit") * np.cos(np.arange(st.n)), _axis_forces(st, 1.0)),
        [lambda lim, st: (1.01 * _limit_vector(lim, st, "limit") * np.eye(st.n)[3], _axis_forces(st, 1.0)),
         lambda lim, st: (-1.01 * _limit_vector(lim, st, "limit") * np.eye(st.n)[7], _axis_forces(st, 1.0))]),
    JointAccelerationLimit: (
        lambda lim, st: (st.qdot_prev + 0.99 * _limit_vector(lim, st, "limit") * st.dt * np.sin(np.arange(st.n)),
                         _axis_forces(st, 1.0)),
        [lambda lim, st: (st.qdot_prev + 1.01 * _limit_vector(lim, st, "limit") * st.dt * np.eye(st.n)[5],
                          _axis_forces(st, 1.0))]),
    NormalForceLimit: (
        lambda lim, st: (np.zeros(st.n), _axis_forces(st, np.linspace(lim.minimum, lim.maximum, st.k + 2)[1:-1])),
        [lambda lim, st: (np.zeros(st.n), _axis_forces(st, [lim.maximum + 0.01] + [lim.maximum / 2] * (st.k - 1))),
         lambda lim, st: (np.zeros(st.n), _axis_forces(st, [lim.maximum / 2] * (st.k - 1) + [lim.minimum - 0.01]))]),
    GripMarginLimit: (
        # on the pyramid's axis, twice the margin from every facet, and tilted by a third of the friction
        lambda lim, st: (np.zeros(st.n), _axis_forces(st, 2 * lim.margin / _sin_beta(st.mu, lim.facets))
                         + [st.mu * lim.margin / 3, 0.0, 0.0]),
        [  # on the axis, half the margin in; a sliding force (on the cone's edge, margin 0); an unloaded contact
         lambda lim, st: (np.zeros(st.n), _axis_forces(st, 0.5 * lim.margin / _sin_beta(st.mu, lim.facets))),
         lambda lim, st: (np.zeros(st.n), np.array([[st.mu * 5.0, 0.0, 5.0]] + [[0.0, 0.0, 5.0]] * (st.k - 1))),
         lambda lim, st: (np.zeros(st.n), _axis_forces(st, [0.0] + [5.0] * (st.k - 1)))]),
}


def _rows(lim, st):
    """The limit's rows over ``y``: its ``(C, l, u)`` and its joint-velocity bounds as rows on ``qdot``."""
    rows, lo, hi = [], [], []
    b = lim.qdot_bounds(st)
    if b is not None:
        rows.append(np.eye(st.n, st.ny))
        lo.append(np.broadcast_to(np.asarray(b[0], dtype=float), (st.n,)))
        hi.append(np.broadcast_to(np.asarray(b[1], dtype=float), (st.n,)))
    c = lim.constraint(st)
    if c is not None:
        C, l, u = (np.atleast_2d(c[0]), np.atleast_1d(c[1]), np.atleast_1d(c[2]))
        assert C.shape[1] == st.ny and l.shape == u.shape == (C.shape[0],)
        rows.append(C)
        lo.append(l)
        hi.append(u)
    assert rows, f"{type(lim).__name__} bounds nothing"
    return np.vstack(rows), np.concatenate(lo), np.concatenate(hi)


def _violation(C, l, u, y) -> float:
    z = C @ y
    return float(max(np.max(l - z), np.max(z - u)))


def _limits(cls) -> list:
    variants = LIMIT_ARGS.get(cls, [{}])
    out = []
    for args in variants:
        try:
            out.append(cls(**args))
        except Exception as err:  # noqa: BLE001 - the message says what to do
            pytest.fail(f"{cls.__name__}({args}) cannot be built: declare its arguments in LIMIT_ARGS ({err!r})")
    return out


@pytest.mark.parametrize("cls", LIMITS, ids=lambda c: c.__name__)
def test_limit_rows_keep_the_feasible_point_and_cut_the_infeasible_ones(recorded, cls):
    assert cls in POINTS, f"give {cls.__name__} a feasible point and infeasible ones in POINTS"
    feasible, infeasible = POINTS[cls]
    assert infeasible
    for lim in _limits(cls):
        for st in recorded[1]:
            C, l, u = _rows(lim, st)
            assert np.all(l <= u)
            qdot, F = feasible(lim, st)
            y = _physical(st, qdot, np.asarray(F, dtype=float))
            assert _violation(C, l, u, y) <= 1e-9, (lim, st.step, "feasible point cut")
            for bad in infeasible:
                qdot, F = bad(lim, st)
                y = _physical(st, qdot, np.asarray(F, dtype=float))
                assert _violation(C, l, u, y) > 1e-6, (lim, st.step, "infeasible point kept")


class _RisingFloor(NormalForceLimit):
    """A subclass whose rows change from step to step: the floor rises by 0.01 N a step."""

    def constraint(self, state):
        C, l, u = super().constraint(state)
        return C, l + 0.01 * state.step, u


def test_the_step_qp_keeps_every_limit(recorded):
    """The step QP's bounds and rows (``StepQP.prepare``), over several states in a row: the tightest of the
    limits' joint-velocity bounds, and their rows stacked in order (a subclass that changes a built-in limit's
    rows among them)."""
    pl = recorded[0]
    s = pl.settings
    limits = [lim for c in LIMITS for lim in _limits(c)] + [_RisingFloor(0.1, 20.0)]
    sq = StepQP(pl.objectives, limits, s.mu, s.facets, s.gap_gain)
    for st in recorded[1] * 2:
        prep = sq.prepare(st)
        bounds = [b for b in (lim.qdot_bounds(st) for lim in limits) if b is not None]
        lo = np.max([np.broadcast_to(b[0], (st.n,)) for b in bounds], axis=0)
        hi = np.min([np.broadcast_to(b[1], (st.n,)) for b in bounds], axis=0)
        np.testing.assert_array_equal(prep.qdot_lower, lo)
        np.testing.assert_array_equal(prep.qdot_upper, hi)
        rows = [c for c in (lim.constraint(st) for lim in limits) if c is not None]
        np.testing.assert_array_equal(prep.Cy, np.vstack([c[0] for c in rows]))
        np.testing.assert_array_equal(prep.ly, np.concatenate([c[1] for c in rows]))
        np.testing.assert_array_equal(prep.uy, np.concatenate([c[2] for c in rows]))


def test_the_recorded_states_are_inside_the_joint_limits(recorded):
    """What the joint-position point above relies on: the grasp keeps q within the hand's limits."""
    for st in recorded[1]:
        assert np.all(st.q >= HAND.lower) and np.all(st.q <= HAND.upper)


# --------------------------------------------------------------------------------------------------
# contact modes

#: The laws (keys of ``laws.step_residuals``) that make each mode's complementarity.
MODE_LAWS = {
    ROLL: ("no slip", "pyramid"),
    PURE_ROLL: ("no slip", "pyramid", "no spin"),
    SLIDE: ("slip along d", "friction on edge", "normal force"),
    UNLOADED: ("zero force",),
    RELAXED: ("relaxed cone",),
}
ANGLES = np.linspace(0.0, 2 * math.pi, 8, endpoint=False) + 0.3


def _assignments(mode, k):
    """The mode on one contact (the others rolling), for each contact, and on every contact; sliding
    contacts get each of ANGLES as slip direction."""
    for modes in [tuple(mode if j == i else ROLL for j in range(k)) for i in range(k)] + [(mode,) * k]:
        for th in (ANGLES if mode == SLIDE else (0.0,)):
            yield modes, np.tile([math.cos(th), math.sin(th)], (k, 1))


def _held_without(st, i):
    """The state with the wrench the contacts must give replaced by one the others give with 1 N each along
    their normals: the paper's cylinder needs all three fingers (two contacts cannot balance its weight and
    inertia), so an unloaded contact is feasible only in such a state."""
    F = np.zeros((st.k, 3))
    F[:, 2] = 1.0
    F[i] = 0.0
    return dataclasses.replace(st, wrench=np.einsum("kij,kj->i", st.wrench_map, F))


def _states_and_assignments(mode, states):
    """Each recorded state with every assignment of ``_assignments``, and the states ``_held_without`` each
    contact with the mode on that contact."""
    for st in states:
        yield st, list(_assignments(mode, st.k))
        for i in range(st.k):
            one = [(m, d) for m, d in _assignments(mode, st.k) if m == tuple(mode if j == i else ROLL
                                                                              for j in range(st.k))]
            yield _held_without(st, i), one


def _solvers(pl, prep):
    split = SplitStep(pl.step_qp)
    split.begin(prep)
    yield "split", split.solve, TOL, RELAXED_FACETS_SPLIT
    yield "joint", lambda modes, dirs: pl.step_qp.solve(prep, modes, dirs), JOINT_TOL, pl.settings.facets


@pytest.fixture(scope="module")
def mode_solutions(recorded):
    """Every solved assignment of ``_assignments``, by mode: ``(core, state, prep, solution, tol, facets)``."""
    pl, states = recorded
    out = {m: [] for m in MODES.values()}
    for m in MODES.values():
        for st, assignments in _states_and_assignments(m, states):
            prep = pl.step_qp.prepare(st)
            for core, solve, tol, relaxed_facets in _solvers(pl, prep):
                for modes, dirs in assignments:
                    sol = solve(modes, dirs)
                    if sol.status == "solved":
                        out[m].append((core, st, prep, sol, tol, relaxed_facets))
    return out


@pytest.mark.parametrize("name", sorted(MODES), ids=str)
def test_every_mode_solves_with_its_complementarity(recorded, mode_solutions, name):
    mode = MODES[name]
    assert mode in MODE_LAWS, f"say which laws of tests/laws.py make {name}'s complementarity in MODE_LAWS"
    pl = recorded[0]
    sols = mode_solutions[mode]
    assert {core for core, *_ in sols} == {"split", "joint"}, f"no assignment with {name} solved by both cores"
    for core, st, prep, sol, tol, relaxed_facets in sols:
        res = step_residuals(st, sol.qdot, sol.force, sol.modes, sol.directions, mu=pl.settings.mu,
                             facets=pl.settings.facets, gap_gain=pl.settings.gap_gain, qdot_lower=prep.qdot_lower,
                             qdot_upper=prep.qdot_upper, relaxed_facets=relaxed_facets)
        where = (core, st.step, sol.modes)
        assert max(res[law] for law in MODE_LAWS[mode]) <= tol, (where, res)
        assert max(res.values()) <= tol, (where, res)     # and every other law of the step
        v, w = relative_velocity(st, sol.qdot)           # the solution's slip and spin are the bodies'
        assert np.abs(sol.slip - v[:, :2]).max() <= tol and np.abs(sol.spin - w[:, 2]).max() <= tol, where
        # and its value is the objective's formulas at it (the joint QP adds 1e-9 |lambda|^2, docs/method.md)
        value = sum(FORMULAS[type(t)](t, st, sol.qdot, sol.force) for t in pl.objectives)
        assert abs(sol.objective - value) <= tol * max(1.0, abs(value)), (where, sol.objective, value)


def test_every_mode_class_is_registered_and_saved_apart():
    """Each mode class sits in ``contact_modes.MODES`` at its code (a new mode file that is not registered fails
    here); saved codes are separate from search codes: the internal search states (relaxed, unloaded) are saved
    as the mode they stand for, never under a code of their own, and every saved code names a ``mode_names``
    entry; ``free`` (a released contact) is a saved code with no mode of the step QP."""
    classes = _public(_subclasses(ContactMode))
    assert {c.name for c in classes} == {m.name for m in MODE_OBJECTS}
    for c in classes:
        assert type(MODE_OBJECTS[c.code]) is c, c
    assert MODE_NAMES == ["roll", "slide", "pure-roll", "free"] and list(SavedMode) == [0, 1, 2, 3]
    for m in MODE_OBJECTS:
        assert 0 <= m.saved < len(MODE_NAMES)
        if m.internal:
            assert MODE_NAMES[m.saved] != m.name and m.saved == SavedMode.SLIDE, m
        else:
            assert MODE_NAMES[m.saved] == m.name, m
    assert saved_modes((ROLL, RELAXED, UNLOADED, SLIDE, PURE_ROLL)) == (0, 1, 1, 1, 2)
    assert SavedMode.FREE not in {m.saved for m in MODE_OBJECTS}


@pytest.mark.parametrize("name", sorted(MODES), ids=str)
def test_mode_force_block_is_its_cone(name):
    """A mode's force columns map non-negative variables into its force set, checked against the cone
    directly: roll / pure-roll inside the true cone (the inscribed pyramid), relaxed inside the cone of
    mu / cos(pi/N), slide on the cone's edge against the slip direction, unloaded nothing."""
    from handplan.step.joint_qp import pyramid_edges
    mode = MODE_OBJECTS[MODES[name]]
    mu, facets = 0.5, 8
    E_in, E_out = pyramid_edges(mu, facets), pyramid_edges(mu, facets, outer=True)
    d = np.array([math.cos(0.7), math.sin(0.7)])
    cols = mode.force_columns(E_in, E_out, mu, d)
    size = mode.block_size(facets)
    if cols is None:
        assert size == 0
        return
    assert cols.shape == (3, size)
    rng = np.random.default_rng(3)
    for _ in range(50):
        F = cols @ rng.uniform(0.0, 1.0, size)
        ft, fn = np.hypot(F[0], F[1]), F[2]
        assert fn >= 0
        if mode.force == F_SLIDE:
            assert abs(ft - mu * fn) <= 1e-12 * max(1.0, fn) and F[:2] @ d <= 1e-15
        else:
            bound = mu / math.cos(math.pi / facets) if mode.force == F_OUT else mu
            assert ft <= bound * fn * (1 + 1e-12)


def test_sliding_is_tested_loaded_and_slipping(mode_solutions):
    """The sliding law above is not met trivially: some sliding contacts carry load (friction mu F_n of some
    1e-3 N on the cone's edge, against the tolerance of 1e-9 N) and some slip."""
    sliding = [(sol.force[i, 2], np.linalg.norm(sol.slip[i])) for *_, sol, _t, _f in mode_solutions[SLIDE]
               for i, m in enumerate(sol.modes) if m == SLIDE]
    assert max(fn for fn, _ in sliding) > 5e-3 and max(speed for _, speed in sliding) > 1e-3


@pytest.fixture(scope="module")
def allegro():
    """The planner of ``examples/allegro_sphere.toml`` (rolling) and its StepStates at steps 0 and 10."""
    from handplan.scenario import build_planner, load_scenario

    pl = build_planner(load_scenario(EXAMPLES / "allegro_sphere.toml", {"planner.modes": "rolling"})[0])
    return pl, _record(pl, (0, 10))


def test_pure_rolling_stops_the_spin_that_rolling_allows(mode_solutions, allegro):
    """On the paper's grasp rolling contacts do not spin (the pure-rolling rows add no rank: the fingers flex
    in planes across the cylinder), so the no-spin law is checked on the Allegro hand too, whose rolling
    fingertips spin (its abduction joints): pure rolling on one contact stops that contact's spin, and the
    solution meets every law of the step."""
    assert max(abs(sol.spin).max() for *_, sol, _t, _f in mode_solutions[ROLL]) < 1e-9
    pl, states = allegro
    s = pl.settings
    checked = 0
    for st in states:
        prep = pl.step_qp.prepare(st)
        for core, solve, tol, _ in _solvers(pl, prep):
            rolling = solve((ROLL,) * st.k, None)
            assert rolling.status == "solved", (core, st.step)
            for i in range(st.k):
                pure = solve(tuple(PURE_ROLL if j == i else ROLL for j in range(st.k)), None)
                if pure.status != "solved":
                    continue  # (pure rolling of a thumb or finger may not reach the motion)
                assert abs(rolling.spin[i]) > 1e-2, (core, st.step, i)
                res = step_residuals(st, pure.qdot, pure.force, pure.modes, pure.directions, mu=s.mu, facets=s.facets,
                                     gap_gain=s.gap_gain, qdot_lower=prep.qdot_lower, qdot_upper=prep.qdot_upper)
                assert max(res.values()) <= tol, (core, st.step, i, res)
                checked += 1
    assert checked >= 2 * len(states)


def test_the_relaxed_mode_bounds_rolling_and_sliding(recorded):
    """RELAXED relaxes ROLL and SLIDE (the bound of the branch and bound): on one contact, its value is at
    most that of rolling and of sliding in every direction there, with the same modes elsewhere."""
    pl, states = recorded
    checked = 0
    for st in states:
        prep = pl.step_qp.prepare(st)
        for core, solve, tol, _ in _solvers(pl, prep):
            rolling = solve((ROLL,) * st.k, None)
            for i in range(st.k):
                relaxed = solve(tuple(RELAXED if j == i else ROLL for j in range(st.k)), None)
                sliding = [solve(tuple(SLIDE if j == i else ROLL for j in range(st.k)),
                                 np.tile([math.cos(th), math.sin(th)], (st.k, 1))) for th in ANGLES]
                for exact in [rolling] + sliding:
                    if exact.status == "solved":
                        assert relaxed.status == "solved", (core, st.step, i)
                        assert relaxed.objective <= exact.objective + tol * max(1.0, abs(exact.objective)), \
                            (core, st.step, i, exact.modes, relaxed.objective, exact.objective)
                        checked += 1
    assert checked > 0
