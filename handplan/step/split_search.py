"""The slip-direction search of one loaded-sliding assignment in one compiled call.

An assignment with loaded sliding contacts depends on their slip angles, so the mode selection
(:meth:`handplan.step.selection.ModeSelector._directions`) evaluates it a dozen times or more: at its
starts, over the coarse scan, and along the Newton refinement (on the equilibrium's manifold when there
is one). Each evaluation is two small QPs whose compiled shortcuts take some twenty microseconds; the
Python around them (the search's own steps, each part's data, working sets and solution objects) took
twice that again. :func:`compiled_search` runs the whole search in the kernel
:func:`handplan.step._kernels._search`: the same starts, scan, Newton steps, projections, tangents and
acceptance tests as the Python search, every evaluation by the parts' compiled shortcuts from the same
cached data, working sets and Farkas vector. When an evaluation needs one of the parts' Python fallbacks
(a shortcut that does not verify), the kernel stops and the Python search runs instead, from the working
sets it had before: the answer is the Python search's, to rounding (sums in the kernel's order rather than
BLAS's).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from handplan.step import _kernels
from handplan.step.split_parts import PartSolution

if TYPE_CHECKING:
    from handplan.step.joint_qp import StepSolution
    from handplan.step.split import SplitStep


def compiled_search(sp: SplitStep, modes: tuple, L: Sequence[int], starts: list, th_slip: np.ndarray,
                    scan: int, newton_iterations: int) -> tuple[StepSolution | None, np.ndarray, int, float] | None:
    """``(best solution or None, its angles, evaluations, smallest objective evaluated)`` of the search,
    or ``None`` when the Python search is to run (no Numba, a recording hook, bounds that cannot hold, a
    force floor that no force can meet, or an evaluation the compiled shortcuts did not verify)."""
    kern = _kernels.get("search")
    if kern is None or sp.on_part is not None or sp.bad_bounds:
        return None
    st = sp.prep.state
    k = st.k
    kr, fr, _, unloaded = sp.roles_of(modes)
    force = _force_data(sp, fr)
    if force is None:
        return None
    fd, fws, cert0 = force
    kd, kws = _kinematic_data(sp, kr)
    P, wp, rank, _, sl_arr = sp._projector(modes)
    md = (P, wp, sp.Wstack, fd[13], sl_arr, max(1.0, float(np.linalg.norm(st.wrench))))
    cert = np.zeros(6) if cert0 is None else np.array(cert0, dtype=float)
    fhas, chas, khas = np.array([fws[3]]), np.array([cert0 is not None]), np.array([kws[2]])
    sw = (fws[0], fws[1], fws[2], fhas, cert, chas, kws[0], kws[1], khas)
    counts = np.zeros(3, dtype=np.int64)
    code, th, _, F, fval, fgrad, x, kval, kgrad, cand_min = kern(
        fd, kd, md, sw, np.array(starts, dtype=float).reshape(len(starts), k), np.asarray(th_slip, dtype=float),
        np.asarray(L, dtype=np.int64), rank, int(scan), int(newton_iterations), float(sp.prep.offset), counts)
    if code < 0:
        return None
    # the search's working sets and Farkas vector become the parts' (as the Python search leaves them)
    if fhas[0]:
        sp._ws[("force", fr)] = ((fws[0], fws[1]), fws[2])
    if khas[0]:
        sp._ws[("kin", kr)] = (kws[0], kws[1])
    if chas[0]:
        sp._farkas[fr] = cert
    sp.stats["shortcut"] += int(counts[1])
    sp.stats["certificate"] += int(counts[2])
    if code == 0:
        return None, th, int(counts[0]), float(cand_min)
    dirs = np.zeros((k, 2))
    for i in fd[15]:
        c, s_ = np.cos(th[i]), np.sin(th[i])
        nd = np.sqrt(c * c + s_ * s_)
        dirs[i] = (c / nd, s_ / nd)
    ks = PartSolution("solved", float(kval), x, kgrad, "shortcut")
    fs = PartSolution("solved", float(fval) + sp.cf, F, fgrad, "shortcut")
    return sp.assemble(modes, dirs, ks, fs, unloaded), th, int(counts[0]), float(cand_min)


def _force_data(sp: SplitStep, fr: tuple) -> tuple[tuple, tuple, np.ndarray | None] | None:
    """``(the kernel's force data, (faces' kinds, their indices, rows' working set, whether they were
    kept), Farkas vector)`` of force roles ``fr`` (copies of the kept working set), or ``None`` when a
    force floor falls on contacts that carry no force (the Python search then says so)."""
    k = len(fr)
    pk, isray, _, aux, floorless = sp._force_step(fr)
    if floorless:
        return None
    _, faces0, ray_idx, slide_idx = aux
    ws = sp._ws.get(("force", fr))
    if ws is None:
        fws = (faces0.copy(), np.zeros(k, dtype=np.int64), np.zeros(sp.Cf.shape[0], dtype=np.int64), False)
    else:
        fws = (ws[0][0].copy(), ws[0][1].copy(), ws[1].copy(), True)
    if sp.Cf.shape[0]:
        Cr, ext_hi, ext_lo, need_pos, need_neg, sscale = sp.sign_arrays()
    else:
        Cr, ext_hi, ext_lo = np.zeros((0, 3 * k)), np.zeros((k, 3, 0)), np.zeros((k, 3, 0))
        need_pos = need_neg = np.zeros(0, dtype=np.bool_)
        sscale = 0.0
    fd = (sp._Hf_unit, sp._gf_unit, sp.Wstack, sp.prep.state.wrench, pk, sp._G[1], sp._Nn[1], sp._G[2], sp._Nn[2],
          isray, sp.Cf, sp.lf, sp.uf, float(sp.sq.mu), np.asarray(ray_idx, dtype=np.int64),
          np.asarray(slide_idx, dtype=np.int64), sp.Hf, sp.gf, float(sp._hf_scale), Cr, ext_hi, ext_lo, need_pos,
          need_neg, float(sscale), faces0)
    return fd, fws, sp._farkas.get(fr)


def _kinematic_data(sp: SplitStep, kr: tuple) -> tuple[tuple, tuple]:
    """``(the kernel's kinematic data, (rows' and bounds' working sets, whether they were kept))`` of
    kinematic roles ``kr`` (copies of the kept working sets)."""
    data = sp._kin_data.get(kr)
    if data is None:
        data = sp._kin_data[kr] = sp._kin_rows(kr)
    A0, b0, _, _, _, _, Ck, lk, uk, lb, ub, (Hs, gs, hs), sl_a, srow_a = data
    ws = sp._ws.get(("kin", kr))
    if ws is None:
        kws = (np.zeros(Ck.shape[0], dtype=np.int64), np.zeros(Hs.shape[0], dtype=np.int64), False)
    else:
        kws = (ws[0].astype(np.int64), ws[1].astype(np.int64), True)
    kd = (A0, b0, sl_a, srow_a, sp.prep.state.n, Hs, gs, float(hs), sp.Hq, sp.gq, float(sp.cq),
          float(sp.sq.lambda_reg), Ck, lk, uk, lb, ub)
    return kd, kws
