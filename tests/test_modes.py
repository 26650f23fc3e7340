"""Mode selection on real step states of the paper's task.

The states are the ones the planner itself builds (captured from ``StepQP.prepare`` during a run of the
paper's task, min-joint-velocity, general modes, zero normal-force floor): the acceleration ramp (step
10, all rolling wins), the start of sliding (step 20), cruise (step 100) and the deceleration (step 170,
fingers I and II sliding, loaded). The same states are also prepared with a 0.01 N floor.

The selector's choice is compared with a brute force over every roll/slide assignment and a grid of slip
directions per sliding contact (plus the unloaded variants, in which a sliding contact carries no force
and its slip is free): the selector must be at least as good.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from handplan.paper import paper_planner
from handplan.step.backends import ProxSuiteSolver
from handplan.step.joint_qp import RELAXED, ROLL, SLIDE, UNLOADED, StepQP
from handplan.step.limits import NormalForceLimit
from handplan.step.selection import ModeSelector, _better

STEPS = (10, 20, 100, 170)
REL = 1e-6
# directions per loaded sliding contact, by the number of loaded sliding contacts in the assignment
GRID = {1: 72, 2: 18, 3: 6}


@pytest.fixture(scope="module")
def run():
    """The planner and the StepStates it built at STEPS."""
    pl = paper_planner("min-joint-velocity", "general", force_min=0.0)
    states = {}
    prepare = pl.step_qp.prepare

    def capture(st):
        if st.step in STEPS:
            states[st.step] = st
        return prepare(st)

    pl.step_qp.prepare = capture
    res = pl.run(steps=max(STEPS) + 1)
    pl.step_qp.prepare = prepare
    return pl, states, res


def step_qp(pl, floor: float = 0.0) -> StepQP:
    """A fresh StepQP of the planner's task (own ProxSuite solver), with the given normal-force floor."""
    limits = [NormalForceLimit(floor, lim.maximum) if isinstance(lim, NormalForceLimit) else lim for lim in pl.limits]
    s = pl.settings
    return StepQP(pl.objectives, limits, s.mu, s.facets, s.gap_gain, ProxSuiteSolver())


def directions(thetas, k, loaded):
    d = np.zeros((k, 2))
    for i, th in zip(loaded, thetas):
        d[i] = (math.cos(th), math.sin(th))
    return d


def brute_force(sq: StepQP, prep) -> dict:
    """Best objective per sliding set S (and overall), over every split of S into unloaded and loaded
    contacts and a grid of directions for the loaded ones, refined once around the best grid point."""
    k = prep.state.k
    best = {(): sq.solve(prep, (ROLL,) * k).objective}
    for r in range(1, k + 1):
        for S in itertools.combinations(range(k), r):
            vals = []
            for nu in range(len(S) + 1):
                for U in itertools.combinations(S, nu):
                    L = [i for i in S if i not in U]
                    modes = tuple(UNLOADED if i in U else SLIDE if i in L else ROLL for i in range(k))
                    if not L:
                        vals.append(sq.solve(prep, modes).objective)
                        continue
                    n = GRID[len(L)]
                    grid = 2 * math.pi * np.arange(n) / n
                    top, top_th = math.inf, None
                    for th in itertools.product(grid, repeat=len(L)):
                        v = sq.solve(prep, modes, directions(th, k, L)).objective
                        if v < top:
                            top, top_th = v, th
                    if top_th is not None:  # refine: half the grid spacing around the best point
                        h = math.pi / n
                        for dth in itertools.product((-h, -h / 2, 0.0, h / 2, h), repeat=len(L)):
                            th = np.array(top_th) + np.array(dth)
                            top = min(top, sq.solve(prep, modes, directions(th, k, L)).objective)
                    vals.append(top)
            best[S] = min(vals)
    return best


CASES = [pytest.param(step, 0.0, id=f"step{step}-floor0") for step in (10, 20, 170)] + \
    [pytest.param(100, 0.01, id="step100-floor0.01")]


@pytest.mark.parametrize("step, floor", CASES)
def test_selector_beats_brute_force(run, step, floor):
    pl, states, _ = run
    sq = step_qp(pl, floor)
    prep = sq.prepare(states[step])
    sel = ModeSelector(step_qp(pl, floor), "general").select(step_qp(pl, floor).prepare(states[step]))
    assert sel.best.status == "solved"
    bf = brute_force(sq, prep)
    best_bf = min(bf.values())
    assert math.isfinite(best_bf)
    assert sel.best.objective <= best_bf + REL * (1 + abs(best_bf)), (sel.best.modes, sel.best.objective, bf)
    # never worse than all-rolling from the same state
    assert sel.best.objective <= bf[()] + REL * (1 + abs(bf[()]))
    # the relaxed QP is a lower bound of every exact assignment with the same sliding set
    k = prep.state.k
    for S, v in bf.items():
        if S and math.isfinite(v):
            rel = sq.solve(prep, tuple(RELAXED if i in S else ROLL for i in range(k)))
            assert rel.status == "solved"
            assert rel.objective <= v + 1e-9 * (1 + abs(v)), (S, rel.objective, v)
    if floor > 0:
        # with a positive floor no sliding assignment beats all-rolling on this grasp (docs/solver-notes.md,
        # "When sliding pays"); that holds near the initial grasp, not here: by step 100 finger III has
        # rolled off the bottom of the cylinder, and sliding fingers I and II (loaded, above the floor)
        # wins by ~25%.
        assert sel.best.modes == (SLIDE, SLIDE, ROLL)
        assert sel.best.objective < 0.8 * bf[()]
        assert np.all(sel.best.force[:, 2] >= floor - 1e-9)


def test_saved_modes_are_the_selectors(run):
    """The run the states come from chose rolling on the ramp and fingers I and II sliding later."""
    _, _, res = run
    assert tuple(res.mode[10]) == (ROLL, ROLL, ROLL)
    for step in (20, 100, 170):
        assert tuple(res.mode[step]) == (SLIDE, SLIDE, ROLL)


@pytest.mark.parametrize("step", STEPS)
def test_same_input_same_choice(run, step):
    pl, states, _ = run
    picks = []
    for _ in range(2):
        sq = step_qp(pl)
        picks.append(ModeSelector(sq, "general").select(sq.prepare(states[step])).best)
    a, b = picks
    assert a.modes == b.modes
    assert np.array_equal(a.directions, b.directions) or np.abs(a.directions - b.directions).max() < 1e-9
    assert abs(a.objective - b.objective) <= 1e-12 * (1 + abs(a.objective))
    # the same selector again (it remembers last directions): same modes
    sq = step_qp(pl)
    selector = ModeSelector(sq, "general")
    prep = sq.prepare(states[step])
    first, again = selector.select(prep).best, selector.select(prep).best
    assert first.modes == again.modes
    assert abs(first.objective - again.objective) <= REL * (1 + abs(first.objective))


def test_tie_rule():
    """Objectives within tie_tol: fewer sliding contacts win, then the lexicographically smaller
    assignment; whatever the order of comparison."""
    from handplan.step.joint_qp import StepSolution

    def sol(modes, obj):
        return StepSolution(tuple(modes), np.zeros((3, 2)), "solved", obj, None, None, None, None, None, None)

    roll, one_a, one_b = sol((0, 0, 0), 1.0), sol((1, 0, 0), 1.0 + 1e-9), sol((0, 1, 0), 1.0)
    assert _better(roll, one_b, 1e-6) and not _better(one_b, roll, 1e-6)
    assert _better(one_b, one_a, 1e-6) and not _better(one_a, one_b, 1e-6)
    assert _better(sol((1, 0, 0), 0.9), roll, 1e-6)  # a real improvement wins
    failed = StepSolution((0, 0, 0), np.zeros((3, 2)), "infeasible", math.inf, None, None, None, None, None, None)
    assert not _better(failed, None, 1e-6) and _better(roll, failed, 1e-6)


def test_mirror_symmetric_tie_on_a_real_state(run):
    """Fingers I and II are mirror images: sliding either one alone (best of 72 directions) gives the same
    objective to rounding; the tie rule picks the same one whichever is compared first. (Step 10: before
    the first sliding step, which breaks the symmetry of the plan: the tie goes to finger II.)"""
    pl, states, _ = run
    sq = step_qp(pl)
    prep = sq.prepare(states[10])
    grid = 2 * math.pi * np.arange(72) / 72
    best = []
    for i in (0, 1):
        modes = tuple(SLIDE if j == i else ROLL for j in range(3))
        sols = [sq.solve(prep, modes, directions([th], 3, [i])) for th in grid]
        best.append(min((s for s in sols if s.status == "solved"), key=lambda s: s.objective))
    a, b = best
    assert abs(a.objective - b.objective) <= 1e-8 * abs(a.objective)
    tie = ModeSelector(sq, "general").tie_tol
    assert _better(b, a, tie) != _better(a, b, tie)
    winner = b if _better(b, a, tie) else a
    assert winner.modes == min(a.modes, b.modes) == (ROLL, SLIDE, ROLL)


@pytest.mark.parametrize("floor", [0.0, 0.01])
def test_local_search_is_no_better_than_enumeration(run, floor):
    pl, states, _ = run
    for step in STEPS:
        sq = step_qp(pl, floor)
        prep = sq.prepare(states[step])
        full = ModeSelector(sq, "general", enumerate_max=4).select(prep).best
        sq2 = step_qp(pl, floor)
        local = ModeSelector(sq2, "general", enumerate_max=0).select(sq2.prepare(states[step])).best
        assert full.status == local.status == "solved"
        assert local.objective >= full.objective - REL * (1 + abs(full.objective)), step
        # on this task they agree
        assert local.modes == full.modes, step
        assert abs(local.objective - full.objective) <= REL * (1 + abs(full.objective)), step


def test_local_search_plans_the_same_run(run):
    """A planner with enumerate_max = 0 (local search) plans the first 40 steps like enumeration."""
    _, _, ref = run
    pl = paper_planner("min-joint-velocity", "general", force_min=0.0)
    pl = type(pl)(pl.hand, pl.obj, pl.motion, pl.q0, pl.objectives, pl.limits,
                  type(pl.settings)(**{**pl.settings.__dict__, "enumerate_max": 0}), ProxSuiteSolver())
    r = pl.run(steps=40)
    assert np.array_equal(r.mode, ref.mode[:40])
    assert np.abs(r.qdot - ref.qdot[:40]).max() < 1e-6
    assert np.all(r.objective >= ref.objective[:40] - REL * (1 + np.abs(ref.objective[:40])))
