"""The slip-direction search of one loaded-sliding assignment in one compiled call, and the step's assignments
that depend on no slip angle in compiled calls of eight.

An assignment with loaded sliding contacts depends on their slip angles, so the mode selection
(:meth:`handplan.step.selection.ModeSelector._directions`) evaluates it a dozen times or more: at its
starts, over the coarse scan, and along the Newton refinement (on the equilibrium's manifold when there
is one). Each evaluation is two small QPs whose compiled shortcuts take some twenty microseconds; the
Python around them (the search's own steps, each part's data, working sets and solution objects) took
twice that again. :func:`compiled_search` runs the whole search in the kernel
:func:`handplan.step._kernels._search`: the same starts, scan, Newton steps, projections, tangents and
acceptance tests as the Python search, every evaluation by the parts' compiled shortcuts from the same
cached data, working sets and Farkas vector. When an evaluation needs one of the parts' Python fallbacks
(a shortcut that does not verify), the kernel stops there; that point is solved by the Python parts, from
the working sets the run had reached, and the search runs again with its answer in a memo (the points
before it are the same, so is every decision); after :data:`_MEMO_ROWS` such points the Python search
runs instead, and so it does at once while more searches have ended that way than with the memo
(``SplitStep.memo_record``, deterministic: it depends on the steps planned). The answer is the Python
search's, to rounding (sums in the kernel's order rather than BLAS's).

:func:`compiled_batch` does the same for the assignments that the selection evaluates first and whose
parts depend on no angle, all-rolling and each sliding set's relaxation (:func:`handplan.step._kernels.
_eval_batch`): their parts go to the per-step caches of :meth:`SplitStep.force` and
:meth:`SplitStep.kinematic` as if those had solved them, and one that needs a Python fallback is solved by
:meth:`SplitStep.solve` instead.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, cast

import numpy as np

from handplan.step import _kernels
from handplan.step.contact_modes import K_SLIDE
from handplan.step.joint_qp import StepSolution
from handplan.step.split_parts import PartSolution, unloaded_directions

if TYPE_CHECKING:
    from handplan.step.split import SplitStep


def compiled_search(sp: SplitStep, modes: tuple, L: Sequence[int], starts: list, th_slip: np.ndarray,
                    scan: int, newton_iterations: int, kin_floor: float = -math.inf
                    ) -> tuple[StepSolution | None, np.ndarray, int, float] | None:
    """``(best solution or None, its angles, evaluations, smallest objective evaluated)`` of the search,
    or ``None`` when the Python search is to run (no Numba, a recording hook, bounds that cannot hold, a
    force floor that no force can meet, or more than :data:`_MEMO_ROWS` points that the compiled shortcuts
    did not verify). Each such point is solved by :meth:`SplitStep.solve` (the parts' Python fallbacks)
    and the search runs again with its answer. ``kin_floor``, a lower bound of the assignment's kinematic
    part at every angle (the relaxation's value), lets the kernel skip the kinematic QP of a point whose
    force part alone already rules it out (:func:`handplan.step._kernels._eval_memo`): the same decisions
    and smallest objective as solving it."""
    kern = _kernels.get("search")
    if kern is None or sp.on_part is not None or sp.bad_bounds:
        return None
    st = sp.prep.state
    k = st.k
    kr, fr, _, unloaded = sp.roles_of(modes)
    fa = _force_of(sp, fr)
    if fa is None:
        return None
    fc, kc, wscale = _step_data(sp, 0 if K_SLIDE not in kr else kr.count(K_SLIDE))
    ka = _kinematic_of(sp, kr)
    P, wp, rank, _, sl_arr = sp._projector(modes)
    md = (P, wp, sp.Wstack, float(sp.sq.mu), sl_arr, wscale)
    starts_a = np.array(starts, dtype=float).reshape(len(starts), k)
    memo = _memo(sp, k, st.n + len(fa[3]))
    keys = (("force", fr), ("kin", kr))
    before = None  # the working sets and Farkas vector this search started from: taken before the first commit
    for _ in range(_MEMO_ROWS + 1):
        sw = _working_sets(sp, fr, kr, st.n + len(fa[3]))
        counts = np.zeros(5, dtype=np.int64)
        abort_th = np.zeros(k)
        code, th, _, F, fval, fgrad, x, kval, kgrad, cand_min = kern(
            fc + fa, kc + ka, md, sw, starts_a, np.asarray(th_slip, dtype=float), np.asarray(L, dtype=np.int64),
            rank, int(scan), int(newton_iterations), float(sp.prep.offset), counts, memo.arrays, abort_th,
            float(kin_floor))
        if code >= 0:
            if memo.count():
                sp.memo_record[0] += 1
            break
        if memo.full() or sp.memo_record[1] > sp.memo_record[0] + 2:
            # more such points than the memo holds, or (on a task where searches meet more of them than it
            # holds more often than not: five contacts) no memo: the Python search, from the state before
            if memo.full():
                sp.memo_record[1] += 1
            if before is not None:
                _restore(sp, fr, before)  # the Python search starts where this search started
            return None
        # a point for the Python parts' fallbacks: solved there from the working sets the run had reached,
        # then the search runs again with its answer (the same points before it, the same decisions)
        if before is None:  # (nothing was committed before: the parts' working sets are the search's start)
            before = ({key: sp._ws.get(key) for key in keys}, sp._farkas.get(fr))
        _commit(sp, fr, kr, sw)
        if not memo.add(abort_th, sp.solve(modes, np.column_stack((np.cos(abort_th), np.sin(abort_th))))):
            _restore(sp, fr, before)
            return None
    else:
        if before is not None:
            _restore(sp, fr, before)
        return None
    _commit(sp, fr, kr, sw)
    _count_paths(sp, counts)
    if code == 0:
        return None, th, int(counts[0]), float(cand_min)
    dirs = _unit_dirs(th, fa[3])
    ks = PartSolution("solved", float(kval), x, kgrad, "shortcut")
    fs = PartSolution("solved", float(fval) + sp.cf, F, fgrad, "shortcut")
    return sp.assemble(modes, dirs, ks, fs, unloaded), th, int(counts[0]), float(cand_min)


#: Points of one search that may need the Python parts before the Python search takes over (each costs a
#: run of the search again: measured best at 2 on the paper's task, where such a search meets 1.6 on average;
#: with five contacts, where a third of the force QPs need DAQP, more would cost more than the Python search).
_MEMO_ROWS = 2

#: The batch kernel's tuples of assignments have this length whatever the hand (chunks of it, the last one
#: padded): Numba types a tuple by its length, so every contact count shares one compilation. Eight is a
#: three-contact step's whole batch (all-rolling and the seven relaxations); dispatching a longer tuple
#: costs about 1 us an entry a call.
BATCH = 8


def _memo(sp: SplitStep, k: int, nx: int) -> _Memo:
    """An empty memo for a search of ``k`` contacts and ``nx`` kinematic variables: the split step's own,
    reused from search to search (a search reads only the rows it added)."""
    memos = sp.memos
    memo = memos.get((k, nx))
    if memo is None:
        memo = memos[(k, nx)] = _Memo(k, 3 * k, nx)
    memo.arrays[-1][0] = 0
    return memo


class _Memo:
    """The answers of the points of a search that the Python parts solved (:func:`_kernels._eval_memo`)."""

    def __init__(self, k: int, nf: int, nx: int):
        R = _MEMO_ROWS
        self.arrays = (np.zeros((R, k)), np.zeros(R, dtype=np.int64), np.zeros(R), np.zeros((R, nf)), np.zeros(R),
                       np.zeros((R, k)), np.zeros((R, nx)), np.zeros(R), np.zeros((R, k)), np.zeros(1, dtype=np.int64))

    def full(self) -> bool:
        return self.count() >= _MEMO_ROWS

    def count(self) -> int:
        return int(self.arrays[-1][0])

    def add(self, th: np.ndarray, sol: StepSolution) -> bool:
        """Keep the answer ``sol`` at the angles ``th``; ``False`` when the memo is full or the answer does
        not fit (a solution without its two parts)."""
        mth, mcode, mobj, mF, mfv, mfg, mx, mkv, mkg, nm = self.arrays
        r = int(nm[0])
        if r >= _MEMO_ROWS:
            return False
        mth[r] = th
        mcode[r] = 0
        if sol.status == "solved":
            if sol.qp is not None or not isinstance(sol.solution, tuple):  # the split's parts, not a joint QP's
                return False
            ks, fs = cast("tuple[PartSolution, PartSolution]", sol.solution)
            if ks.x is None or fs.x is None or ks.grad is None or fs.grad is None or len(ks.x) != mx.shape[1]:
                return False
            mcode[r], mobj[r] = 1, sol.objective
            mF[r], mfv[r], mfg[r] = fs.x, fs.value, fs.grad
            mx[r], mkv[r], mkg[r] = ks.x, ks.value, ks.grad
        nm[0] = r + 1
        return True


def _unit_dirs(th: np.ndarray, sliding: np.ndarray) -> np.ndarray:
    """The unit slip directions (k, 2) of the sliding contacts at the angles ``th`` (zero elsewhere)."""
    dirs = np.zeros((len(th), 2))
    for i in sliding:
        a = float(th[i])
        c, s_ = math.cos(a), math.sin(a)  # as the kernels compute them (the C library)
        nd = math.sqrt(c * c + s_ * s_)
        dirs[i] = (c / nd, s_ / nd)
    return dirs


def compiled_batch(sp: SplitStep, assignments: list[tuple]) -> list[StepSolution] | None:
    """The solutions of assignments with no loaded sliding contact (as :meth:`SplitStep.solve` gives them, in
    order), their parts kept in the step's caches; a kinematic part already cached is taken from there.
    ``None`` when the Python parts are to run: no Numba, a recording hook, bounds that cannot hold, a force
    part already cached, or two assignments that share a part to solve."""
    kern = _kernels.get("eval_batch")
    if kern is None or sp.on_part is not None or sp.bad_bounds or not assignments:
        return None
    st = sp.prep.state
    k, n = st.k, st.n
    roles = [sp.roles_of(m) for m in assignments]
    forces = [r[1] for r in roles]
    fresh_kin = [r[0] for r in roles if r[0] not in sp.cache_kin]
    if any(r[2] for r in roles) or any(f in sp.cache_force for f in forces) or len(set(forces)) < len(forces) \
            or len(set(fresh_kin)) < len(fresh_kin):
        return None
    fas, kas, sws = [], [], []
    for kr, fr, _, _ in roles:
        fa = _force_of(sp, fr)
        if fa is None:  # a force floor no force meets: the Python part says so
            return None
        fas.append(fa)
        kas.append(_kinematic_of(sp, kr))
        sws.append(_working_sets(sp, fr, kr, n))
    with_kin = np.array([r[0] not in sp.cache_kin for r in roles], dtype=np.bool_)
    fc, kc, _ = _step_data(sp, 0)
    N = len(assignments)
    codes, objs, fvals, kvals = np.zeros(N, dtype=np.int64), np.zeros(N), np.zeros(N), np.zeros(N)
    Fs, xs = np.zeros((N, 3 * k)), np.zeros((N, n))
    slips, spins = np.zeros((N, k, 2)), np.zeros((N, k))
    counts = np.zeros(5, dtype=np.int64)
    offset = float(sp.prep.offset)
    for c0 in range(0, N, BATCH):  # chunks of BATCH assignments, the last one padded: one tuple length
        c1 = min(N, c0 + BATCH)
        pad = BATCH - (c1 - c0)
        kern(np.int64(c1 - c0), fc, tuple(fas[c0:c1]) + (fas[c0],) * pad, kc, tuple(kas[c0:c1]) + (kas[c0],) * pad,
             tuple(sws[c0:c1]) + (sws[c0],) * pad, with_kin[c0:c1], offset, codes[c0:c1], objs[c0:c1], Fs[c0:c1],
             fvals[c0:c1], xs[c0:c1], kvals[c0:c1], counts, sp.Bt, sp.Dz, sp.at, sp.cz, slips[c0:c1], spins[c0:c1])
    _count_paths(sp, counts)
    out = []
    zk = np.zeros(k)
    for i, (modes, (kr, fr, _, unloaded), sw) in enumerate(zip(assignments, roles, sws)):
        _commit(sp, fr, kr, sw)
        if codes[i] < 0:  # a part for its Python fallback (neither part's cache entry is made)
            out.append(sp.solve(modes))
            continue
        if codes[i] == 0:
            sp.cache_force[fr] = PartSolution("infeasible", math.inf, None, None, "certificate")
            out.append(_failed(modes, k, "infeasible"))
            continue
        fs = sp.cache_force[fr] = PartSolution("solved", float(fvals[i]) + sp.cf, Fs[i], zk, "shortcut")
        if not with_kin[i]:
            ks = sp.cache_kin[kr]
            out.append(sp.assemble(modes, np.zeros((k, 2)), ks, fs, unloaded) if ks.status == "solved"
                       else _failed(modes, k, ks.status))
            continue
        ks = sp.cache_kin[kr] = PartSolution("solved", float(kvals[i]), xs[i], zk, "shortcut")
        dirs = unloaded_directions(np.zeros((k, 2)), slips[i], unloaded)
        out.append(StepSolution(modes, dirs, "solved", float(objs[i]), xs[i, :n].copy(), Fs[i].reshape(k, 3),
                                slips[i], spins[i], None, (ks, fs)))
    return out


def _count_paths(sp: SplitStep, counts: np.ndarray) -> None:
    """The kernels' counts of the parts each path decided (shortcut, certificate, dual solved, dual infeasible)
    into ``SplitStep.stats``."""
    sp.stats["shortcut"] += int(counts[1])
    sp.stats["certificate"] += int(counts[2])
    sp.stats["dual"] += int(counts[3]) + int(counts[4])


def _failed(modes: tuple, k: int, status: str) -> StepSolution:
    return StepSolution(modes, np.zeros((k, 2)), status, math.inf, None, None, None, None, None, None)


def _step_data(sp: SplitStep, ns: int) -> tuple[tuple, tuple, float]:
    """The step's force data, kinematic data for ``ns`` slip columns and the search's residual scale
    ``max(1, |w|)``, shared by every assignment: made once a step for each ``ns`` (and ``dual_method``, which
    may be set within a step), the force data and the scale once a step for all ``ns``."""
    key = (ns, bool(sp.dual_method))
    data = sp.step_data.get(key)
    if data is None:
        fkey = ("force", bool(sp.dual_method))
        force = sp.step_data.get(fkey)
        if force is None:
            force = sp.step_data[fkey] = _make_force_data(sp)
        data = sp.step_data[key] = (force[0], _make_kin_data(sp, ns), force[1])
    return data


def _make_force_data(sp: SplitStep) -> tuple[tuple, float]:
    """The force data of :func:`_step_data` and the search's residual scale."""
    st = sp.prep.state
    k = st.k
    if sp.Cf.shape[0]:
        Cr, ext_hi, ext_lo, need_pos, need_neg, sscale = sp.sign_arrays()
    else:
        Cr, ext_hi, ext_lo = np.zeros((0, 3 * k)), np.zeros((k, 3, 0)), np.zeros((k, 3, 0))
        need_pos = need_neg = np.zeros(0, dtype=np.bool_)
        sscale = 0.0
    # Hf and gf as C-contiguous writable copies: the objective's blocks are read-only views or new arrays
    # by step, and each layout or flag would compile the kernels again
    Hf, gf = np.array(sp.Hf, order="C"), np.array(sp.gf, order="C")
    fc = (sp._Hf_unit, sp._gf_unit, sp.Wstack, sp.prep.state.wrench, sp._G[1], sp._Nn[1], sp._G[2], sp._Nn[2], sp.Cf,
          sp.lf, sp.uf, float(sp.sq.mu), Hf, gf, float(sp._hf_scale), Cr, ext_hi, ext_lo, need_pos, need_neg,
          float(sscale), bool(sp.dual_method))
    w = st.wrench
    return fc, max(1.0, math.sqrt(float(w @ w)))  # numpy.linalg.norm's formula, without its checks


def _make_kin_data(sp: SplitStep, ns: int) -> tuple:
    """The kinematic data of :func:`_step_data` for ``ns`` slip columns."""
    common = sp._kin_step().get(ns)
    if common is None:
        common = sp._kin_step()[ns] = sp._kin_common(ns)
    Su, bu, Sp, rhs, (H, g, Ck, lk, uk, lb, ub, (Hs, gs, hs)) = common
    kc = (sp.prep.state.n, Hs, gs, float(hs), sp.Hq, sp.gq, float(sp.cq), float(sp.sq.lambda_reg), Ck, lk, uk, lb, ub,
          Su, bu, Sp, rhs)
    return kc


def _force_of(sp: SplitStep, fr: tuple) -> tuple | None:
    """An assignment's force data (pyramid kinds, ray flags, ray and sliding contacts, default faces), or
    ``None`` when a force floor falls on contacts that carry no force."""
    pk, isray, _, aux, floorless = sp._force_step(fr)
    if floorless:
        return None
    _, faces0, ray_idx, slide_idx = aux
    return pk, isray, _int_array(ray_idx), _int_array(slide_idx), faces0


def _kinematic_of(sp: SplitStep, kr: tuple) -> tuple:
    """An assignment's kinematic rows as the kernels gather them from the step's candidate rows
    (:func:`handplan.step._kernels._gather_rows`: which candidates, which are slip rows, unscaled) and its slip
    columns' contacts and first rows: its template, the same every step."""
    tmpl = sp._kin_tmpl.get(kr)
    if tmpl is None:
        tmpl = sp._kin_tmpl[kr] = sp._kin_template(kr)
    return tmpl[0], tmpl[6], tmpl[4], tmpl[5]


def _working_sets(sp: SplitStep, fr: tuple, kr: tuple, nx: int) -> tuple:
    """Copies of an assignment's kept working sets and Farkas vector, with flags of whether they were
    kept, in the kernels' layout (``nx``: its kinematic variables)."""
    k = len(fr)
    ws = sp._ws.get(("force", fr))
    if ws is None:
        aux = sp._force_step(fr)[3]
        fws = (aux[1].copy(), np.zeros(k, dtype=np.int64), np.zeros(sp.Cf.shape[0], dtype=np.int64))
    else:
        fws = (ws[0][0].copy(), ws[0][1].copy(), ws[1].copy())
    kws0 = sp._ws.get(("kin", kr))
    if kws0 is None:
        kws = (np.zeros(sp.Ck.shape[0], dtype=np.int64), np.zeros(nx, dtype=np.int64))
    else:
        kws = (kws0[0].astype(np.int64), kws0[1].astype(np.int64))
    cert0 = sp._farkas.get(fr)
    cert = np.zeros(6) if cert0 is None else np.array(cert0, dtype=float)
    return (fws[0], fws[1], fws[2], np.array([ws is not None]), cert, np.array([cert0 is not None]), kws[0], kws[1],
            np.array([kws0 is not None]))


def _commit(sp: SplitStep, fr: tuple, kr: tuple, sw: tuple) -> None:
    """The working sets and Farkas vector a compiled call left become the parts' (as the Python parts leave
    them)."""
    ffk, ffj, wcf, fhas, cert, chas, wck, wbk, khas = sw
    if fhas[0]:
        sp._ws[("force", fr)] = ((ffk, ffj), wcf)
    if khas[0]:
        sp._ws[("kin", kr)] = (wck, wbk)
    if chas[0]:
        sp._farkas[fr] = cert


def _restore(sp: SplitStep, fr: tuple, before: tuple[dict, np.ndarray | None]) -> None:
    """Put back the working sets and Farkas vector a search started from."""
    ws, cert = before
    for key, value in ws.items():
        if value is None:
            sp._ws.pop(key, None)
        else:
            sp._ws[key] = value
    if cert is None:
        sp._farkas.pop(fr, None)
    else:
        sp._farkas[fr] = cert


_INT_ARRAYS: dict[tuple, np.ndarray] = {}


def _int_array(values: list) -> np.ndarray:
    """``values`` as an int64 array, made once per distinct list (the kernels only read it)."""
    key = tuple(values)
    arr = _INT_ARRAYS.get(key)
    if arr is None:
        arr = _INT_ARRAYS[key] = np.asarray(values, dtype=np.int64).reshape(-1)
    return arr
