"""The force QP of the split step (:mod:`handplan.step.split`, the module docstring): on the pyramids' faces,
its sign and Farkas certificates of infeasibility, the edge form and the fallbacks (DAQP, the phase-1
verdict)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike

from handplan.exceptions import HandplanError
from handplan.step import _kernels
from handplan.step.active_set import INF
from handplan.step.backends import QPProblem
from handplan.step.contact_modes import F_IN, F_OUT, F_SLIDE, F_ZERO
from handplan.step.contact_modes.base import pyramid_edges
from handplan.step.force_qp import APEX, INTERIOR, OFF, ON, ForceResult, classify, facet_normals, solve_force_qp
from handplan.step.split_parts import _BIG, PartSolution, _unit_rows

if TYPE_CHECKING:
    from handplan.step.joint_qp import Prepared, StepQP

#: Sectors of tangential-force directions (opposite to the slip) in :meth:`ForcePart.surface_above`.
SURFACE_SECTORS = 8

#: Sectors whose kept Farkas vector no longer holds that :meth:`ForcePart.surface_certified` seeks again by
#: least squares (some 10 us each compiled, 60 us through SciPy) before it gives up (the kept vectors of the
#: others stay, to be re-checked when next asked): a drifting vector fails in pairs of mirror sectors, while
#: a contact that can slide again fails in most of them.
REFRESH_MAX = 4

#: Facets of the circumscribed pyramid of every other contact in the contact bounds' QPs.
BOUND_FACETS = 8

#: What :meth:`ForcePart._force_shortcut` returns when a certificate proves the part infeasible.
_INFEASIBLE = object()


class ForcePart:
    """The force part of :class:`handplan.step.split.SplitStep` (a mixin: the state is the split step's)."""

    # the split step's state this part reads (set by SplitStep.__init__ and begin), declared for the types
    sq: StepQP
    prep: Prepared
    stats: dict[str, int]
    on_part: Callable[[dict], None] | None
    Hf: np.ndarray
    gf: np.ndarray
    cf: float
    Cf: np.ndarray
    lf: np.ndarray
    uf: np.ndarray
    Wstack: np.ndarray
    pyr_in: tuple[np.ndarray, np.ndarray] | None
    pyr_out: tuple[np.ndarray, np.ndarray] | None
    cache_force: dict
    _ws: dict
    _farkas: dict
    _force_static: dict
    _fstep: dict
    _G: tuple
    _Nn: tuple
    _hf_scale: float
    _Hf_unit: np.ndarray
    _gf_unit: np.ndarray
    _no_rays: np.ndarray
    _no_cert: np.ndarray
    _sign_packed: tuple
    _sign_data: Any
    dual_method: bool
    _floorless_keep: tuple[np.ndarray, np.ndarray, np.ndarray, dict]
    stats_bounds: dict[str, int]
    _bound_certs: dict
    _bound_Y: dict
    _sector_Y: dict

    if TYPE_CHECKING:  # the kinematic part's and the split step's (SplitStep has them all)
        def _phase1(self, p: QPProblem) -> str: ...

        def held_projection(self, held: tuple) -> tuple[np.ndarray, np.ndarray, int]: ...

    def force(self, roles: tuple, dirs: np.ndarray) -> PartSolution:
        """The force QP of per-contact force roles (``F_*``) and slip directions ``dirs`` (k, 2), on the
        pyramids' faces (:mod:`handplan.step.force_qp`)."""
        key = roles if F_SLIDE not in roles else None
        if key is not None and key in self.cache_force:
            return self.cache_force[key]
        t0 = time.perf_counter() if self.on_part is not None else 0.0
        out = self._force(roles, dirs)
        if self.on_part is not None:
            self.on_part({"kind": "force", "roles": roles, "seconds": time.perf_counter() - t0,
                          "status": out.status, "path": out.path, "x": out.x,
                          "qp": self.force_problem(roles, dirs)})
        if key is not None:
            self.cache_force[key] = out
        return out

    def _force(self, roles: tuple, dirs: np.ndarray) -> PartSolution:
        st = self.prep.state
        k = st.k
        pk, isray, slide, aux, floorless = self._force_step(roles)
        if floorless:
            # a force floor on a contact that carries no force: infeasible, whatever the rest
            return PartSolution("infeasible", math.inf, None, None, "certificate")
        if not aux[0] and self._off_range(pk):
            self.stats["certificate"] += 1
            return PartSolution("infeasible", math.inf, None, None, "certificate")
        rays = self._rays(aux, dirs) if aux[0] else self._no_rays
        if self.Cf.shape[0] and self._sign_certificate(pk, isray, rays):
            self.stats["certificate"] += 1
            return PartSolution("infeasible", math.inf, None, None, "certificate")
        wkey = ("force", roles)
        ws = self._ws.get(wkey)
        shortcut, path = self._force_shortcut(roles, pk, isray, rays, ws, aux[1])
        if shortcut is _INFEASIBLE:
            self.stats[path] += 1
            return PartSolution("infeasible", math.inf, None, None, path)
        res = cast("ForceResult | None", shortcut)  # not the sentinel: a result or None
        pyr: list = []  # read only when the shortcut did not verify (then set below)
        ray_list: list = []
        if res is None or not res.verified:
            pyr = [self.pyr_in if pk[i] == 1 else self.pyr_out if pk[i] == 2 else None for i in range(k)]
            ray_list = [rays[i] if isray[i] else None for i in range(k)]
        if res is None:  # no Numba, or the kernel met a case for the Python solver
            faces = None if ws is None else [(int(a), int(b)) for a, b in zip(ws[0][0], ws[0][1])]
            res = solve_force_qp(self.Hf, self.gf, self.Wstack, st.wrench, pyr, ray_list, self.Cf, self.lf,
                                 self.uf, faces, ws[1] if ws else None)
            if res.iterations < 0:
                self.stats["certificate"] += 1
                return PartSolution("infeasible", math.inf, None, None, "certificate")
        if not res.verified:
            A_e, b_e, Y_e = self._edge_form(roles, dirs)
            res, path = self._force_fallback(roles, dirs, pyr, ray_list, A_e, b_e, Y_e)
            if res is None:  # path: "certificate" or "phase1" (infeasible), or "failed"
                return PartSolution("failed" if path == "failed" else "infeasible", math.inf, None, None, path)
        self.stats[path] += 1
        return self._force_solution(roles, dirs, res, path, wkey)

    def surface_above(self, i: int, prunes: Callable[[float], bool], start: float = 0.0) -> bool:
        r"""Whether a lower bound of the force part's value over every assignment in which contact ``i``
        slides loaded (whatever its slip direction and the other contacts' roles) passes ``prunes``, a test
        that passes for a value when it passes for a smaller one.

        A loaded sliding contact's force lies on the friction cone's surface,
        :math:`F_{t,i} = -\mu F_{n,i} d_i` (eq. 23), which the relaxation (force anywhere in the
        circumscribed pyramid) forgets: when the relaxed optimum holds contact ``i`` well inside its cone,
        every slip direction of it costs more than the relaxation says, and the relaxed bound prunes
        nothing. Cut the circle of tangential-force directions into :data:`SURFACE_SECTORS` sectors of
        half-width :math:`h = \pi / K` about unit vectors :math:`u_s`; the cone's surface over a sector lies
        in the convex set

        .. math:: \{F_i \in P_{out} : u_s^T F_{t,i} \ge \mu \cos h\, F_{n,i}\}

        (a point of the surface at angle :math:`\phi` has :math:`u_s^T F_{t,i} = \mu F_{n,i}\cos(\phi - s)`),
        so the force QP with contact ``i`` in that set and every other contact in the circumscribed pyramid
        :math:`P_{out}` (which holds the inner pyramid, the cone, its edges and zero: every role of an exact
        assignment; not the relaxation's 64-facet pyramid, which no variant has)
        bounds every assignment whose contact ``i`` slides in that sector, and the smallest of the :math:`K`
        sector QPs bounds them all. :math:`P_{out}` is here the 8-facet circumscribed pyramid (any
        circumscribed one is valid; fewer facets, faster QPs). The QPs are small and dense (the forces, the
        equilibrium, the facets, the force rows); DAQP solves them, and each value is lowered by ``1e-9``
        of itself (DAQP's optimality is to 1e-12). A sector that DAQP finds infeasible counts as ``inf``
        only with a Farkas vector (:meth:`_certified`: kept across steps and re-checked first, so that on
        the paper's task, where unloading any finger or sliding the lower one is infeasible, a step mostly
        re-checks last step's vectors, without DAQP; a vector that no longer holds is sought again by least
        squares); a sector DAQP does not solve otherwise, or without a vector, fails the test: the bound is
        then unknown.

        The sectors are solved lazily, once a step each, from the one holding the angle ``start`` [rad]
        (the direction of the contact's tangential force in the relaxation at hand, where the smallest
        usually is): the first sector whose value fails ``prunes`` answers ``False``, so a contact whose
        bound is weak costs one small QP a step."""
        key = ("surface", i)
        memo = self._fstep.get(key)
        if memo is None:
            memo = self._fstep[key] = {}
        low = memo.get("min")
        if low is not None:
            return prunes(low)
        first = memo.get("first")
        if first is not None and not prunes(first):
            return False  # the sector asked first this step already fails
        order = memo.get("order")
        if order is None:
            K = SURFACE_SECTORS
            s0 = int(math.floor((start % (2 * math.pi)) / (2 * math.pi / K))) % K
            order = [s0]
            for j in range(1, K // 2 + 1):
                order += [(s0 + j) % K, (s0 - j) % K]
            order = memo["order"] = list(dict.fromkeys(order))
        for sec in order:
            v = memo.get(sec)
            if v is None:
                v = memo[sec] = self._surface_sector(i, sec)
                if "first" not in memo:
                    memo["first"] = v
            if not prunes(v):
                return False
        memo["min"] = min(memo[sec] for sec in order)
        return True

    def surface_certified(self, i: int) -> bool:
        """Whether contact ``i``'s surface bound (:meth:`surface_above`) is infinite by Farkas vectors
        (:meth:`_certified`), one for each sector: those kept from earlier steps, each re-checked on this
        step, and for at most :data:`REFRESH_MAX` sectors whose kept vector no longer holds a new one by least
        squares; no QP is solved (``False`` as soon as a sector has no kept vector, or no vector holds)."""
        if self.sq.mu <= 0:
            return False
        K = SURFACE_SECTORS
        if any(("surface", i, sec) not in self._bound_certs for sec in range(K)):
            return False
        memo = self._fstep.get(("surface", i))
        if memo is None:
            memo = self._fstep[("surface", i)] = {}
        kern = _kernels.get("bound_certs")
        ok = None
        if kern is not None:  # every sector's vector in one compiled call (each answer _certified's)
            Ys, offs, totals = self._sector_edges(i)
            w = self.prep.state.wrench
            ys = np.array([self._bound_certs[("surface", i, sec)] for sec in range(K)], dtype=float)
            ok = kern(self.Wstack, Ys, offs, ys, w, self._wscale(), totals)
            if int(np.count_nonzero(~ok)) > REFRESH_MAX:
                return False
        refreshed = 0
        for sec in range(K):
            v = memo.get(sec)
            if v is None:
                key, cut = ("surface", i, sec), self._sector_cut(sec)
                if ok is not None and ok[sec]:
                    self.stats_bounds["certificate"] += 1
                elif not (ok is None and self._certified(key, i, cut, fresh=False)):
                    # a kept vector that no longer holds: sought again by least squares (a few at most)
                    refreshed += 1
                    if refreshed > REFRESH_MAX or not self._certified(key, i, cut, fresh=True):
                        return False
                v = memo[sec] = math.inf
            if v != math.inf:
                return False
        memo["min"] = math.inf
        return True

    def _sector_cut(self, sec: int) -> tuple[float, float, float]:
        r"""The half-plane ``(u_x, u_y, c)`` of sector ``sec`` of :meth:`surface_above`: :math:`u^T F_t \ge c
        F_n`, ``u`` the sector's middle direction, :math:`c = \mu \cos(\pi / K)`."""
        h = math.pi / SURFACE_SECTORS
        m = (2 * sec + 1) * h
        return (math.cos(m), math.sin(m), self.sq.mu * math.cos(h))

    def _sector_edges(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Contact ``i``'s sectors for the compiled check of :meth:`surface_certified`: their edge matrices
        (:meth:`_bound_edges`) side by side, the column offsets (``K + 1``) and each one's sum of normal-force
        ceilings (:meth:`_ceiling`); the edges kept across steps, the ceilings made once a step."""
        k, mu = self.prep.state.k, self.sq.mu
        K = SURFACE_SECTORS
        got = self._sector_Y.get((i, k, mu))
        if got is None:
            blocks = [self._bound_edges(("surface", i, sec), i, self._sector_cut(sec)) for sec in range(K)]
            offs = np.cumsum([0] + [Y.shape[1] for Y, _ in blocks]).astype(np.int64)
            got = self._sector_Y[(i, k, mu)] = (np.ascontiguousarray(np.hstack([Y for Y, _ in blocks])), offs,
                                                [carrying for _, carrying in blocks])
        totals = self._fstep.get(("ceils", i))
        if totals is None:
            totals = self._fstep[("ceils", i)] = np.array([self._ceiling(("surface", i, sec), carrying)
                                                           for sec, carrying in enumerate(got[2])])
        return got[0], got[1], totals

    def _wscale(self) -> float:
        """The wrench's scale ``max(1, max |w|)`` of the certificate margins (:meth:`_certified`), once a step."""
        wscale = self._fstep.get("wscale")
        if wscale is None:
            wscale = self._fstep["wscale"] = max(1.0, float(np.abs(self.prep.state.wrench).max()))
        return wscale

    def _ceiling(self, key: tuple, carrying: list) -> float:
        """The sum of the normal-force ceilings (:meth:`_normal_caps`) of the contacts ``carrying`` force in the
        contact bound's QP ``key`` (:meth:`_certified`), once a step."""
        ceil = self._fstep.get(("ceil", key))
        if ceil is None:
            caps = self._normal_caps()
            ceil = self._fstep[("ceil", key)] = float(sum(caps[j] for j in carrying))
        return ceil

    def surface_bound(self, i: int) -> float:
        """The whole bound of :meth:`surface_above` for contact ``i`` (every sector solved): a lower bound
        of the force part's value [-] over every assignment in which contact ``i`` slides loaded
        (``-inf`` when unknown)."""
        self.surface_above(i, lambda v: True)
        return float(self._fstep[("surface", i)]["min"])

    def zero_bound(self, j: int) -> float:
        """The bound of :meth:`zero_above` for contact ``j``: a lower bound of the force part's value [-]
        over every assignment in which contact ``j`` carries no force (``-inf`` when unknown)."""
        self.zero_above(j, lambda v: True)
        return float(self._fstep[("zero", j)])

    def zero_above(self, j: int, prunes: Callable[[float], bool]) -> bool:
        r"""Whether a lower bound of the force part's value over every assignment in which contact ``j``
        carries no force (unloaded) passes ``prunes`` (a test that passes for a value when it passes for a
        smaller one): the force QP with :math:`F_j = 0` and every other contact in the 8-facet circumscribed
        pyramid (which holds every role's force in an exact assignment), solved by DAQP once a step, its
        value lowered by ``1e-9`` of itself; ``inf`` when a Farkas vector proves it infeasible
        (:meth:`_certified`), and unknown (the test fails) when DAQP does not solve it otherwise. A contact
        that carries much of the load (a finger below the object) makes every assignment that unloads it
        cost far more than the relaxation says."""
        key = ("zero", j)
        v = self._fstep.get(key)
        if v is None:
            v = self._fstep[key] = self._zero_value(j)
        return prunes(v)

    def _zero_value(self, j: int) -> float:
        if self.sq.mu <= 0:
            return -math.inf
        tried = ("zero", j) in self._bound_certs
        if tried and self._recertified(("zero", j), j, None):
            return math.inf
        H, g, A, bu, bl, sense = self._bound_base()
        zb = self._fstep.get("zero_base")
        if zb is None:  # the same rows, the sector's row replaced by three equalities F_j = 0
            m = A.shape[0] - 1
            Az = np.zeros((m + 3, A.shape[1]))
            Az[:m] = A[:m]
            zb = self._fstep["zero_base"] = (Az, np.r_[bu[:m], np.zeros(3)], np.r_[bl[:m], np.zeros(3)],
                                             np.r_[sense[:m], np.full(3, 5, dtype=np.intc)].astype(np.intc))
        Az, buz, blz, sz = zb
        Az[-3:] = 0.0
        Az[-3:, 3 * j:3 * j + 3] = np.eye(3)
        # contact j's facet rows add nothing to F_j = 0 but degeneracy: free them (the others' are >= 0)
        k, nf = self.prep.state.k, BOUND_FACETS
        blz[6:6 + k * nf] = 0.0
        blz[6 + j * nf:6 + (j + 1) * nf] = -1e30
        return self._bound_qp(H, g, Az, buz, blz, sz, ("zero", j), j, None, tried)

    def _recertified(self, key: tuple, i: int, cut: tuple | None) -> bool:
        """:meth:`_certified` by the vector kept for ``key``, or by a new one when it no longer holds (no DAQP
        first: a QP infeasible at an earlier step mostly still is)."""
        return self._certified(key, i, cut, fresh=False) or self._certified(key, i, cut, fresh=True)

    def _bound_qp(self, H: np.ndarray, g: np.ndarray, A: np.ndarray, bu: np.ndarray, bl: np.ndarray,
                  sense: np.ndarray, key: tuple, i: int, cut: tuple | None, tried: bool) -> float:
        """A contact bound's QP by DAQP: its value lowered by ``1e-9`` of itself; ``inf`` when DAQP finds no
        solution and a fresh Farkas vector proves it infeasible (:meth:`_certified`; not sought again when
        the kept one was just ``tried``); else ``-inf`` (unknown)."""
        import daqp

        x, _, flag, _ = daqp.solve(H, g, A, bu, bl, sense, primal_tol=1e-12, dual_tol=1e-12)
        if flag != 1:
            if flag < 0 and not tried and self._certified(key, i, cut, fresh=True):
                return math.inf
            self.stats_bounds["unsolved"] += 1
            return -math.inf
        self.stats_bounds["solved"] += 1
        val = float(0.5 * x @ (H @ x) + g @ x + self.cf)
        return val - 1e-9 * abs(val)

    def _certified(self, key: tuple, i: int, cut: tuple | None, fresh: bool) -> bool:
        r"""Whether a Farkas vector proves a contact bound's QP infeasible, so that its bound is ``inf``: the
        vector kept for ``key`` from an earlier step, re-checked on this step's equilibrium
        (``fresh=False``), or one found now by non-negative least squares (``fresh=True``: after DAQP found
        the QP infeasible, or in place of a kept vector that no longer holds; kept when it holds, dropped
        when none does).

        In edge form every contact's force is a non-negative combination of its set's edges at unit normal
        force (:meth:`_bound_edges`): the 8-facet circumscribed pyramid's for the other contacts; for
        contact ``i``, the vertices of that pyramid's octagon clipped by the sector's half-plane
        :math:`u^T t \ge c` (``cut = (u_x, u_y, c)``), or none (``cut = None``: zero force). Let :math:`s
        \le 0` be the smallest of :math:`y^T W_j g` over every edge ``g`` of every contact ``j`` (or zero).
        A feasible force has :math:`y^T w = \sum y^T W_j F_j \ge s N`, ``N`` its total normal force (the
        edges are at unit normal force). So :math:`y^T w < 0` proves the equilibrium impossible when
        :math:`s = 0`, and when :math:`s < 0` for every ``N`` below :math:`y^T w / s`: with ``N`` at most
        the normal-force ceilings of the contacts that carry force (force rows on one normal force each),
        summed to :math:`N_{max}`, it holds when :math:`-y^T w - |s| N_{max}` exceeds :math:`10^{-9}
        |y|` times the wrench's scale (the margin fresh vectors have by construction: :math:`y^T w =
        -|y|^2`, :math:`|y| > 10^{-9}` of that scale). :math:`s < 0` is the common case, not a rare one:
        the least squares leave :math:`y^T W_j g` at rounding level, about -1e-16, on the edges they use,
        and a kept vector drifts with the state; without ceilings no vector is accepted then and the bound
        stays unknown (a planner with a :class:`handplan.step.limits.NormalForceLimit`, which every scenario
        has, has them). The ceilings are the one use of the force rows; the rest of them, and the
        objective, are left out (a relaxation) (:func:`handplan.step._kernels._bound_cert`, compiled;
        :func:`_bound_cert_holds` without Numba). A fresh vector is kept moved off the edges it touches
        (:func:`_centred_farkas`) when the moved one holds (the least squares' own vector otherwise); compiled,
        the least squares (the kernels' Lawson-Hanson), the move and the test are one call
        (:func:`handplan.step._kernels._bound_fresh`), without Numba SciPy's ``nnls``."""
        y = None if fresh else self._bound_certs.get(key)
        if y is None and not fresh:
            return False
        Y, carrying = self._bound_edges(key, i, cut)
        w = self.prep.state.wrench
        wscale = self._wscale()
        if y is None:
            fresh_kern = _kernels.get("bound_fresh") if Y.shape[1] else None
            if fresh_kern is not None:  # the least squares, the test and the move in one compiled call
                ok, y = fresh_kern(self.Wstack, Y, w, wscale, self._ceiling(key, carrying),
                                   np.int64(50 * Y.shape[1]))
                if not ok:
                    self._bound_certs.pop(key, None)
                    return False
                self._bound_certs[key] = y
                self.stats_bounds["certificate"] += 1
                return True
            if Y.shape[1] == 0:  # no force at all: y = -w proves it unless nothing needs balancing
                y = -np.asarray(w, dtype=float)
            else:
                from scipy.optimize import nnls

                A_e = self.Wstack @ Y
                try:
                    xs, rnorm = nnls(A_e, w, maxiter=50 * max(1, A_e.shape[1]))
                except Exception:
                    self._bound_certs.pop(key, None)
                    return False
                if rnorm <= 1e-9 * wscale:
                    self._bound_certs.pop(key, None)
                    return False
                y = A_e @ xs - w
        ceil = self._ceiling(key, carrying)
        kern = _kernels.get("bound_cert")

        def holds(v: np.ndarray) -> bool:
            if kern is not None:
                return bool(kern(self.Wstack, Y, v, w, wscale, ceil))
            return _bound_cert_holds(self.Wstack, Y, v, w, wscale, ceil)

        if fresh and Y.shape[1]:  # the vector moved off the edges it touches first, when it holds
            yc = _centred_farkas(A_e, xs, y, w)
            if yc is not None and holds(yc):
                y = yc
        if not holds(y):
            if fresh:
                self._bound_certs.pop(key, None)  # a vector that no longer holds is not kept
            return False
        if fresh:
            self._bound_certs[key] = y
        self.stats_bounds["certificate"] += 1
        return True

    def _bound_edges(self, key: tuple, i: int, cut: tuple | None) -> tuple[np.ndarray, list]:
        """The edge matrix ``Y`` (3k, m) of a contact bound's QP in edge form (:meth:`_certified`), each column
        an edge at unit normal force of one contact's set, and the contacts that carry force; kept across
        steps (it depends on the friction coefficient, the contact count and ``key`` alone)."""
        k, mu = self.prep.state.k, self.sq.mu
        got = self._bound_Y.get((key, k, mu))
        if got is None:
            E8 = pyramid_edges(mu, BOUND_FACETS, outer=True)
            blocks = []
            for j in range(k):
                if j != i:
                    blocks.append((j, E8))
                elif cut is not None:
                    poly = _clip_polygon(E8[:2].T, cut)
                    if len(poly):
                        blocks.append((j, np.vstack((poly.T, np.ones(len(poly))))))
            Y = np.zeros((3 * k, sum(G.shape[1] for _, G in blocks)))
            c0 = 0
            for j, G in blocks:
                Y[3 * j:3 * j + 3, c0:c0 + G.shape[1]] = G
                c0 += G.shape[1]
            got = self._bound_Y[(key, k, mu)] = (Y, [j for j, _ in blocks])
        return got

    def _normal_caps(self) -> list:
        """Each contact's normal-force ceiling [N] among this step's force rows (rows on its normal force
        alone), ``inf`` when it has none."""
        caps = self._fstep.get("caps")
        if caps is None:
            keep = getattr(self, "_caps_keep", None)
            if keep is not None and keep[0] is self.Cf and keep[1] is self.uf:
                caps = keep[2]  # the same rows as the last step (kept while read-only, as _sign_rows's)
            else:
                k = self.prep.state.k
                caps = [math.inf] * k
                for q in range(self.Cf.shape[0]):
                    nz = np.flatnonzero(self.Cf[q])
                    if len(nz) == 1 and nz[0] % 3 == 2 and self.Cf[q, nz[0]] > 0 and self.uf[q] < _BIG:
                        j = int(nz[0]) // 3
                        caps[j] = min(caps[j], float(self.uf[q] / self.Cf[q, nz[0]]))
                self._caps_keep = (self.Cf, self.uf, caps)
            self._fstep["caps"] = caps
        return caps

    def _bound_base(self) -> tuple:
        """The data of the contact bounds' QPs this step (:meth:`surface_above`, :meth:`zero_above`): the
        force objective; the equilibrium (equalities), every contact's 8 facet rows of the circumscribed
        pyramid, the force rows, and a last row for a sector (set by :meth:`_surface_sector`)."""
        base = self._fstep.get("bound_base")
        if base is None:
            st = self.prep.state
            k, mu = st.k, self.sq.mu
            N = facet_normals(pyramid_edges(mu, BOUND_FACETS, outer=True))
            nf = N.shape[0]
            mc = self.Cf.shape[0]
            A = np.zeros((6 + k * nf + mc + 1, 3 * k))
            A[:6] = self.Wstack
            for j in range(k):
                A[6 + j * nf:6 + (j + 1) * nf, 3 * j:3 * j + 3] = N
            bu = np.full(A.shape[0], 1e30)
            bl = np.zeros(A.shape[0])
            bu[:6] = bl[:6] = st.wrench
            if mc:
                A[6 + k * nf:6 + k * nf + mc] = self.Cf
                bu[6 + k * nf:6 + k * nf + mc] = np.minimum(self.uf, 1e30)
                bl[6 + k * nf:6 + k * nf + mc] = np.maximum(self.lf, -1e30)
            sense = np.zeros(A.shape[0], dtype=np.intc)
            sense[:6] = 5  # equalities
            base = self._fstep["bound_base"] = (np.ascontiguousarray(self.Hf), np.ascontiguousarray(self.gf), A,
                                                bu, bl, sense)
        return base

    def _surface_sector(self, i: int, sec: int) -> float:
        """The bound of :meth:`surface_above` over sector ``sec`` of contact ``i``: ``inf`` when a Farkas
        vector proves it infeasible (:meth:`_certified`), ``-inf`` when DAQP does not solve it otherwise, or
        without friction."""
        if self.sq.mu <= 0:
            return -math.inf
        cut = self._sector_cut(sec)
        key = ("surface", i, sec)
        tried = key in self._bound_certs
        if tried and self._recertified(key, i, cut):  # infeasible at an earlier step: most likely still
            return math.inf
        H, g, A, bu, bl, sense = self._bound_base()
        A[-1] = 0.0
        A[-1, 3 * i:3 * i + 3] = (cut[0], cut[1], -cut[2])
        return self._bound_qp(H, g, A, bu, bl, sense, key, i, cut, tried)

    def _force_step(self, roles: tuple) -> tuple:
        """``(pyramid kinds, ray flags, sliding flags, aux, floorless)`` of force roles this step (see
        :meth:`_static_of` and :meth:`_floorless_of`)."""
        step = self._fstep.get(roles)
        if step is None:
            static = self._force_static.get(roles)
            if static is None:
                static = self._force_static[roles] = self._static_of(roles)
            step = self._fstep[roles] = (*static, self._floorless_of(roles))
        return step

    def _off_range(self, pk: np.ndarray) -> bool:
        r"""Whether no force on the pyramid contacts (``pk > 0``; the others carry none) balances the wrench,
        whatever the faces, friction and force rows: with friction the linear span of each pyramid is
        :math:`R^3`, so the forces' wrenches span the range of those contacts' columns :math:`W_C`, and
        :math:`y = P_\perp w` (:meth:`held_projection`), of norm above 1e-6 of the face kernel's scale
        :math:`\max(1, |w|_\infty, |g_F|_\infty)` (``g_F`` at unit curvature), is a Farkas vector of the
        equilibrium (:math:`y^T W_C = 0`, :math:`y^T w = |y|^2 > 0`). Directions of :math:`W_C` with singular
        values below 1e-12 of its largest count as outside its range (using them would take forces some
        1e12 times the wrench). Asked when some contact carries no force (the variant bounds and unloaded
        variants, which mostly end here: one projection a step for each set of force-carrying contacts,
        instead of the force QP's kernel finding the equilibrium inconsistent on the largest faces); a
        wrench nearer the range, or below that scale, goes on to the force QP, as before."""
        kinds = pk.tolist()
        if 0 not in kinds:
            return False  # every contact carries force (all-rolling, a relaxation): not worth a projection
        return self.off_range_held(tuple(i for i, x in enumerate(kinds) if x > 0))

    def off_range_held(self, held: tuple) -> bool:
        """:meth:`_off_range` of the force-carrying contacts ``held`` (the others carry none; at least one
        does not), once a step for each ``held``."""
        key = ("off", held)
        off = self._fstep.get(key)
        if off is None:
            if self.sq.mu > 0:
                wp = self.held_projection(held)[1]
                # the face kernel's scale (it reads its equilibrium residuals against 1e-10 of it), once a step
                scale = self._fstep.get("scale")
                if scale is None:
                    scale = self._fstep["scale"] = max(1.0, float(np.abs(self.prep.state.wrench).max()),
                                                       float(np.abs(self._gf_unit).max(initial=0.0)))
                off = bool(math.sqrt(float(wp @ wp)) > 1e-6 * scale)
            else:
                off = False  # frictionless: a pyramid is its normal alone (the force QP decides)
            self._fstep[key] = off
        return off

    def _rays(self, aux: tuple, dirs: np.ndarray) -> np.ndarray:
        """Each ray contact's force direction (k, 3): on the cone's edge against the slip (sliding), or the
        normal (no friction: the pyramid is its axis, a force along the normal only)."""
        _, _, ray_idx, slide_idx = aux
        mu = self.sq.mu
        rays = np.zeros((dirs.shape[0], 3))
        for i in ray_idx:
            rays[i, 2] = 1.0
        if slide_idx:
            dl = dirs.tolist()  # Python floats: the same double arithmetic, less overhead for three contacts
            for i in slide_idx:
                rays[i, 0] = -mu * dl[i][0]
                rays[i, 1] = -mu * dl[i][1]
        return rays

    def _force_shortcut(self, roles: tuple, pk: np.ndarray, isray: np.ndarray, rays: np.ndarray, ws: tuple | None,
                        faces0: np.ndarray) -> tuple[ForceResult | object | None, str]:
        """The compiled shortcut (the cached certificate, the faces, a new certificate by NNLS and, for a case
        the faces do not decide, the dual active-set method, in one call: :func:`handplan.step._kernels.
        _force_part`): ``(outcome, path)``, the outcome its :class:`ForceResult`, ``None`` for the Python
        solver, or ``_INFEASIBLE``, and the path that decided it (``"shortcut"``, ``"certificate"`` or
        ``"dual"``); without Numba only the cached certificate is tried. ``faces0``: the largest faces (no
        guess)."""
        st = self.prep.state
        k = len(roles)
        fk = self._farkas.get(roles)
        kern = _kernels.get("force_part")
        if kern is None:
            if fk is not None and _wrench_certificate(fk, self.Wstack, st.wrench, pk, self._G, rays, isray):
                return _INFEASIBLE, "certificate"
            return None, "shortcut"
        cert = _kernels.get("wrench_cert")
        if fk is not None and cert is not None:
            # the cached Farkas vector by the small kernel alone, before the working sets' copies and the
            # shortcut's two dozen arguments
            if cert(fk, self.Wstack, st.wrench, pk, self._G[1], self._G[2], rays, isray):
                return _INFEASIBLE, "certificate"
            fk = None  # checked: the shortcut need not check it again
        if ws is None:
            ffk = faces0.copy()
            ffj = np.zeros(k, dtype=np.int64)
            wc = np.zeros(self.Cf.shape[0], dtype=np.int64)
        else:
            ffk, ffj, wc = ws[0][0].copy(), ws[0][1].copy(), ws[1].copy()
        status, F, y, its = kern(self._Hf_unit, self._gf_unit, self.Wstack, st.wrench, pk, self._G[1],
                                 self._Nn[1], self._G[2], self._Nn[2], rays, isray, self.Cf, self.lf, self.uf,
                                 ffk, ffj, wc, ws is None, 12, 1e-9, 1e-9,
                                 self._no_cert if fk is None else fk, fk is not None, bool(self.dual_method))
        if status == _kernels.FARKAS:
            self._farkas[roles] = y
        if status in (_kernels.INFEASIBLE, _kernels.FARKAS, _kernels.CACHED):
            return _INFEASIBLE, "certificate"
        if status == _kernels.DUAL_INFEASIBLE:
            return _INFEASIBLE, "dual"
        if status in (_kernels.VERIFIED, _kernels.DUAL):
            path = "shortcut" if status == _kernels.VERIFIED else "dual"
            return ForceResult(F, True, (ffk, ffj), wc, y * self._hf_scale, its), path
        if status == _kernels.UNVERIFIED:
            return ForceResult(None, False, (ffk, ffj), wc, None, its), "shortcut"
        return None, "shortcut"

    def _force_solution(self, roles: tuple, dirs: np.ndarray, res: ForceResult, path: str,
                        wkey: tuple) -> PartSolution:
        """A solved force part: its working set kept, its value and its slip-direction derivatives."""
        k, mu = len(roles), self.sq.mu
        faces = res.faces
        if not isinstance(faces, tuple):
            faces = (np.array([f[0] for f in faces], dtype=np.int64), np.array([f[1] for f in faces], dtype=np.int64))
        self._ws[wkey] = (faces, np.asarray(res.rows, dtype=np.int64))
        F = res.F
        if not (F is not None and res.y is not None):  # a verified result has its forces and multipliers
            raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                "(a verified result has its forces and multipliers)")
        HF = self.Hf @ F
        val = float(0.5 * F @ HF + self.gf @ F + self.cf)
        grad = np.zeros(k)
        if F_SLIDE in roles:
            # in Python floats (the same double arithmetic as numpy's scalars, without their overhead)
            gradF = (HF + self.gf + self.Wstack.T @ res.y).tolist()
            Fl, dl = F.tolist(), dirs.tolist()
            for i in range(k):
                if roles[i] == F_SLIDE:
                    fn = Fl[3 * i + 2]
                    grad[i] = fn * mu * (gradF[3 * i] * dl[i][1] - gradF[3 * i + 1] * dl[i][0])
        return PartSolution("solved", val, F, grad, path)

    def _static_of(self, roles: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple]:
        """Per force-role assignment: each contact's pyramid (1 inscribed, 2 circumscribed, 0 none), whether
        its force is a ray, whether it slides, and ``(any ray, the largest faces, the ray contacts, the
        sliding contacts)`` (the same every step: they depend on the roles and ``mu`` only)."""
        k, mu = len(roles), self.sq.mu
        pk = np.zeros(k, dtype=np.int64)
        isray = np.zeros(k, dtype=np.bool_)
        for i, ro in enumerate(roles):
            if mu == 0 and ro in (F_IN, F_OUT) or ro == F_SLIDE:
                isray[i] = True
            elif ro == F_IN:
                pk[i] = 1
            elif ro == F_OUT:
                pk[i] = 2
        slide = np.array([ro == F_SLIDE for ro in roles])
        faces0 = np.where(pk > 0, INTERIOR, np.where(isray, ON, APEX)).astype(np.int64)
        aux = (bool(isray.any()), faces0, np.flatnonzero(isray).tolist(), np.flatnonzero(slide).tolist())
        return pk, isray, slide, aux

    def _sign_certificate(self, pk: np.ndarray, isray: np.ndarray, rays: np.ndarray) -> bool:
        r"""Is a force-bound row unreachable by sign alone? Every force is a non-negative combination of its
        set's generators (the pyramid's edges, the sliding ray, nothing when unloaded), so a row
        :math:`l \le c^T F` whose coefficients :math:`c^T g` over every generator are :math:`\le 0` cannot
        reach a bound :math:`l > 0` (and :math:`c^T g \ge 0` everywhere cannot reach :math:`u < 0`): e.g. a
        grip margin on a sliding contact, whose force lies on the cone's edge. Only the rows with such a
        bound are looked at; the pyramids' coefficients are made once a step."""
        rows, Cr, ext, need_pos, need_neg, scale = self._sign_rows()
        if not len(rows):
            return False
        hi = np.zeros(len(rows))
        lo = np.zeros(len(rows))
        for i in range(len(pk)):
            if pk[i]:
                mx, mn = ext[i, int(pk[i])]
            elif isray[i]:
                mx = mn = Cr[:, 3 * i:3 * i + 3] @ rays[i]
            else:
                continue
            np.maximum(hi, mx, out=hi)
            np.minimum(lo, mn, out=lo)
        return bool(np.any((hi <= scale) & need_pos) or np.any((lo >= -scale) & need_neg))

    def _sign_rows(self) -> tuple:
        """``(rows, their coefficients, {(contact, pyramid kind): (largest, smallest) coefficient over the
        edges}, rows with a positive lower bound, rows with a negative upper bound, zero tolerance)`` of
        :meth:`_sign_certificate`, made once a step."""
        sign = self._sign_data
        if sign is None:
            C, l, u = self.Cf, self.lf, self.uf
            keep = getattr(self, "_sign_keep", None)
            if keep is not None and keep[0] is C and keep[1] is l and keep[2] is u and keep[3] is self._G:
                # the same rows and pyramids as the last step (kept while read-only): the same data
                sign = self._sign_data = keep[4]
        if sign is None:
            rows = floor_rows(l, u)
            Cr = C[rows]
            k = C.shape[1] // 3
            ext = {}
            for i in range(k):
                Ci = Cr[:, 3 * i:3 * i + 3]
                for kind in (1, 2):
                    cg = Ci @ self._G[kind]
                    ext[i, kind] = (cg.max(axis=1), cg.min(axis=1))
            scale = 1e-12 * max(1.0, float(np.max(np.abs(C), initial=0.0)))
            sign = self._sign_data = (rows, Cr, ext, l[rows] > 1e-12, u[rows] < -1e-12, scale)
            self._sign_keep = (C, l, u, self._G, sign)
        return sign

    def sign_arrays(self) -> tuple:
        """:meth:`_sign_rows` as arrays for the compiled kernels: ``(coefficients (rows, 3k), largest and
        smallest (k, 3, rows), positive lower bounds, negative upper bounds, tolerance)``, made once for the
        same rows."""
        sign = self._sign_rows()
        keep = getattr(self, "_sign_packed", None)
        if keep is not None and keep[0] is sign:
            return keep[1]
        rows, Cr, ext, need_pos, need_neg, scale = sign
        k = self.Cf.shape[1] // 3
        hi = np.zeros((k, 3, len(rows)))
        lo = np.zeros((k, 3, len(rows)))
        for (i, kind), (mx, mn) in ext.items():
            hi[i, kind], lo[i, kind] = mx, mn
        packed = (np.ascontiguousarray(Cr, dtype=float).reshape(len(rows), 3 * k), hi, lo,
                  np.asarray(need_pos, dtype=np.bool_).reshape(-1), np.asarray(need_neg, dtype=np.bool_).reshape(-1),
                  float(scale))
        self._sign_packed = (sign, packed)
        return packed

    def _floorless_of(self, roles: tuple) -> bool:
        """Whether a force bound of this step that excludes zero falls on contacts that all carry no force
        (remembered per roles while the step hands out the same read-only rows)."""
        C, l, u = self.Cf, self.lf, self.uf
        keep = getattr(self, "_floorless_keep", None)
        if keep is None or keep[0] is not C or keep[1] is not l or keep[2] is not u:
            keep = self._floorless_keep = (C, l, u, {})
        out = keep[3].get(roles)
        if out is None:
            out = keep[3][roles] = self._floorless_now(roles)
        return out

    def _floorless_now(self, roles: tuple) -> bool:
        C, l, u = self.Cf, self.lf, self.uf
        if not C.shape[0]:
            return False
        rows = floor_rows(l, u)
        if not len(rows):
            return False
        k = len(roles)
        zero = np.array([ro == F_ZERO for ro in roles])
        carries = np.any(C[rows].reshape(len(rows), k, 3)[:, ~zero, :] != 0, axis=(1, 2))
        return bool(not np.all(carries))

    def force_problem(self, roles: tuple, dirs: np.ndarray) -> QPProblem:
        r"""The force QP in the solver-neutral form of :class:`handplan.step.backends.QPProblem` (for benchmarks and
        tests): variables ``F`` (3k); :math:`WF = w`; a sliding contact's force on its ray
        (:math:`F_i \times`-free rows :math:`t_1^TF_i = t_2^TF_i = 0` with :math:`t_{1,2} \perp (-\mu d_i, 1)`,
        and :math:`F_{n,i} \ge 0`), an unloaded contact's force zero; facet rows :math:`n_j^TF_i \ge 0`
        of each pyramid; the force-bound rows."""
        st = self.prep.state
        k, mu = st.k, self.sq.mu
        A_rows: list[np.ndarray] = [self.Wstack]
        b_rows: list[np.ndarray] = [st.wrench]
        C_rows: list[np.ndarray] = []
        l_rows: list[ArrayLike] = []
        u_rows: list[ArrayLike] = []
        for i in range(k):
            ro = roles[i]
            sel = np.zeros((3, 3 * k))
            sel[:, 3 * i:3 * i + 3] = np.eye(3)
            if ro == F_ZERO:
                A_rows.append(sel)
                b_rows.append(np.zeros(3))
            elif ro == F_SLIDE or mu == 0:
                ray = np.array([-mu * dirs[i, 0], -mu * dirs[i, 1], 1.0]) if ro == F_SLIDE else np.array([0, 0, 1.0])
                U = np.linalg.svd(ray[None, :])[2][1:]  # two unit vectors orthogonal to the ray
                A_rows.append(U @ sel)
                b_rows.append(np.zeros(2))
                C_rows.append(sel[2:3])
                l_rows.append([0.0])
                u_rows.append([INF])
            else:
                pyramid = self.pyr_in if ro == F_IN else self.pyr_out
                if not (pyramid is not None):  # mu > 0 here
                    raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                        "(mu > 0 here)")
                Nn = pyramid[1]
                C_rows.append(Nn @ sel)
                l_rows.append(np.zeros(Nn.shape[0]))
                u_rows.append(np.full(Nn.shape[0], INF))
        if self.Cf.shape[0]:
            C_rows.append(self.Cf)
            l_rows.append(self.lf)
            u_rows.append(self.uf)
        n = 3 * k
        C = np.vstack(C_rows) if C_rows else np.zeros((0, n))
        l = np.concatenate(l_rows) if l_rows else np.zeros(0)
        u = np.concatenate(u_rows) if u_rows else np.zeros(0)
        return QPProblem(self.Hf.copy(), self.gf.copy(), np.vstack(A_rows), np.concatenate(b_rows), C,
                         np.asarray(l, dtype=float), np.asarray(u, dtype=float), np.full(n, -INF), np.full(n, INF))

    def _edge_form(self, roles: tuple, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The equilibrium in edge form ``A x = b``, ``x >= 0`` (edge weights, normal forces) and ``F = Y x``."""
        st = self.prep.state
        k, sq = st.k, self.sq
        blocks = []
        for i in range(k):
            ro = roles[i]
            if ro == F_IN:
                blocks.append(sq.E_in)
            elif ro == F_OUT:
                if not (self.pyr_out is not None):  # a circumscribed pyramid: mu > 0
                    raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                        "(a circumscribed pyramid: mu > 0)")
                blocks.append(self.pyr_out[0])
            elif ro == F_SLIDE:
                blocks.append(np.array([[-sq.mu * dirs[i, 0]], [-sq.mu * dirs[i, 1]], [1.0]]))
            else:
                blocks.append(np.zeros((3, 0)))
        nx = sum(b.shape[1] for b in blocks)
        Y = np.zeros((3 * k, nx))
        c0 = 0
        for i, b in enumerate(blocks):
            Y[3 * i:3 * i + 3, c0:c0 + b.shape[1]] = b
            c0 += b.shape[1]
        A = self.Wstack @ Y
        b = st.wrench.copy()
        A, b, self._edge_norms = _unit_rows(A, b)
        return A, b, Y

    def _force_fallback(self, roles: tuple, dirs: np.ndarray, pyr: list, rays: list, A: np.ndarray, b: np.ndarray,
                        Y: np.ndarray) -> tuple[ForceResult | None, str]:
        """A Farkas certificate (non-negative least squares, cheap) first; else DAQP on the facet form (then
        the edge form), its faces verified; else the phase-1 QP's verdict."""
        from handplan.step.backends import QPProblem, _solve_qpsolvers

        fk = _farkas_vector(A, b)
        if fk is not None:
            self._farkas[roles] = fk / self._edge_norms  # in wrench space: y = r / row norms
            self.stats["certificate"] += 1
            return None, "certificate"
        st = self.prep.state
        k = st.k
        reg = self.sq.lambda_reg
        nx = Y.shape[1]
        H = Y.T @ self.Hf @ Y + 2 * reg * np.eye(nx)
        g = Y.T @ self.gf
        C = self.Cf @ Y if self.Cf.shape[0] else np.zeros((0, nx))
        l, u = self.lf, self.uf
        if C.shape[0]:
            # rows of non-negative weights with a lower bound <= 0 are implied by x >= 0 (and degenerate)
            l = np.where(np.all(C >= 0, axis=1) & (l <= 0), -INF, l)
            C, l, u, _ = _unit_rows(C, l, u)
        p = QPProblem(H, g, A, b, C, l, u, np.zeros(nx), np.full(nx, INF))
        # DAQP on the facet form over the forces (well conditioned), then on the edge form
        F = _solve_qpsolvers(self.force_problem(roles, dirs), "daqp")
        if F is None:
            x = _solve_qpsolvers(p, "daqp")
            F = Y @ x if x is not None else None
        if F is not None:
            faces = []
            for i in range(k):
                Fi = F[3 * i:3 * i + 3]
                if pyr[i] is not None:
                    faces.append(classify(Fi, pyr[i][0], pyr[i][1]))
                elif rays[i] is not None:
                    faces.append((ON, 0) if Fi[2] > 1e-9 else (OFF, 0))
                else:
                    faces.append((APEX, 0))
            rows = np.zeros(self.Cf.shape[0], dtype=np.int8)
            if self.Cf.shape[0]:
                CF = self.Cf @ F
                rows[(self.lf > -_BIG) & (CF - self.lf <= 1e-7)] = -1
                rows[(self.uf < _BIG) & (self.uf - CF <= 1e-7)] = 1
            res = solve_force_qp(self.Hf, self.gf, self.Wstack, st.wrench, pyr, rays, self.Cf, self.lf, self.uf,
                                 faces, rows, max_changes=24)
            if res.verified:
                return res, "daqp"
        verdict = self._phase1(p)
        return None, verdict


def floor_rows(l: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The force rows whose bounds exclude zero (a force floor, or a ceiling below zero), by index."""
    return np.flatnonzero((l > 1e-12) | (u < -1e-12))


def _wrench_certificate(y: np.ndarray, W: np.ndarray, w: np.ndarray, pk: np.ndarray, G: tuple, rays: np.ndarray,
                        isray: np.ndarray) -> bool:
    r"""Does the wrench-space vector ``y`` prove the equilibrium infeasible: :math:`y^T W_i g \ge 0` for
    every edge ``g`` of every contact's friction set (pyramid ``G[pk_i]``, or the ray ``rays_i``) and
    :math:`y^T w < 0`?"""
    scale = float(np.linalg.norm(y)) * max(1.0, float(np.linalg.norm(w)))
    if scale == 0 or not y @ w < -1e-7 * scale:
        return False
    M = (W.T @ y).reshape(-1, 3)
    for i in range(len(pk)):
        if pk[i]:
            if np.min(M[i] @ G[pk[i]]) < -1e-12 * scale:
                return False
        elif isray[i] and M[i] @ rays[i] < -1e-12 * scale:
            return False
    return True


def _farkas_holds(r: np.ndarray, A: np.ndarray, b: np.ndarray) -> bool:
    """Does ``r`` prove ``{x >= 0 : Ax = b}`` empty (``A^T r >= 0`` and ``b^T r < 0``)?"""
    scale = float(np.linalg.norm(r))
    if scale == 0:
        return False
    return bool(np.min(A.T @ r, initial=0.0) >= -1e-12 * scale and b @ r < -1e-7 * scale)


def _bound_cert_holds(W: np.ndarray, Y: np.ndarray, y: np.ndarray, w: np.ndarray, wscale: float,
                      total: float) -> bool:
    """:func:`handplan.step._kernels._bound_cert` in NumPy (the same test, for a run without Numba; the
    sums run in another order, so the two may differ when the test is at rounding level)."""
    yw = float(y @ w)
    margin = 1e-9 * math.sqrt(float(y @ y)) * wscale
    if not yw < -margin:
        return False
    vals = Y.T @ (W.T @ y)
    low = float(np.min(vals, initial=0.0))
    if not math.isfinite(low):
        return False
    low = min(low, 0.0)
    return low == 0.0 or (math.isfinite(total) and -yw + low * total > margin)


def _centred_farkas(A: np.ndarray, x: np.ndarray, y: np.ndarray, w: np.ndarray) -> np.ndarray | None:
    r"""A Farkas vector of :math:`\{A x = w, x \ge 0\}` moved into the interior of the cone of such vectors,
    so that it keeps holding while the problem drifts from step to step (:meth:`ForcePart._certified` keeps
    it); ``None`` when there is no such move.

    Non-negative least squares gives :math:`x` and :math:`y = A x - w`, with :math:`A^T y \ge 0` and
    :math:`y^T w = -|y|^2 < 0`, but :math:`A_j^T y = 0` (to rounding) on every column it uses
    (:math:`x_j > 0`): the smallest drift of :math:`A` can make one of them negative, and the vector then
    holds only through the normal-force ceilings. With :math:`z` the least-norm solution of
    :math:`A_a^T z = 1` over those columns, :math:`y + t z` has :math:`A_a^T (y + t z) = t > 0`; ``t`` is half
    the largest step that keeps every other column's value non-negative and :math:`(y + t z)^T w \le y^T w /
    2`, and at most :math:`|y| / |z|`. The caller accepts the result only when it passes the same test as
    any vector."""
    act = x > 0
    if not act.any():
        return None
    Aa = A[:, act]
    try:
        z = np.linalg.lstsq(Aa.T, np.ones(Aa.shape[1]), rcond=None)[0]
    except np.linalg.LinAlgError:
        return None
    nz = float(np.sqrt(z @ z))
    if not (np.isfinite(nz) and nz > 0):
        return None
    v, u = A.T @ y, A.T @ z
    t = float(np.sqrt(y @ y)) / nz
    neg = u < 0
    if neg.any():
        t = min(t, float(np.min(np.maximum(v[neg], 0.0) / -u[neg])))
    zw, yw = float(z @ w), float(y @ w)
    if zw > 0:
        t = min(t, -yw / (2 * zw))
    if not (np.isfinite(t) and t > 0):
        return None
    return y + 0.5 * t * z


def _clip_polygon(P: np.ndarray, cut: tuple) -> np.ndarray:
    r"""The convex polygon ``P`` (vertices in order, (m, 2)) clipped by the half-plane
    :math:`u^T t \ge c`, ``cut = (u_x, u_y, c)`` (Sutherland-Hodgman, one plane): its vertices (m', 2)."""
    u, c = np.array(cut[:2]), float(cut[2])
    out = []
    m = len(P)
    for a in range(m):
        p, q = P[a], P[(a + 1) % m]
        sp_, sq_ = float(u @ p) - c, float(u @ q) - c
        if sp_ >= 0:
            out.append(p)
        if (sp_ >= 0) != (sq_ >= 0):
            out.append(p + (q - p) * (sp_ / (sp_ - sq_)))
    return np.array(out).reshape(-1, 2)


def _farkas_vector(A: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """A Farkas vector of ``{x >= 0 : Ax = b}`` by non-negative least squares, or ``None``.

    At the NNLS optimum :math:`x^*` the residual :math:`r = Ax^* - b` satisfies :math:`A^Tr \\ge 0` and
    :math:`b^Tr = -|r|^2`; a residual that is not zero is therefore a certificate of infeasibility (of the
    equilibrium with non-negative edge weights and normal forces, a relaxation of the force QP)."""
    from scipy.optimize import nnls

    if A.shape[1] == 0:  # no force at all: feasible only when nothing needs balancing
        r = -b
        return r if _farkas_holds(r, A, b) else None
    try:
        x, rnorm = nnls(A, b, maxiter=50 * A.shape[1])
    except Exception:
        return None
    if rnorm <= 1e-6:
        return None
    r = A @ x - b
    return r if _farkas_holds(r, A, b) else None
