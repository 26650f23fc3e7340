r"""The step QP split into a kinematic QP and a force QP (the fast step core).

With the contact modes and slip directions fixed, the step QP of :mod:`handplan.step.joint_qp` separates
exactly: no built-in objective term or limit couples the joint velocities with the contact forces, and
the only link between them, the slip direction ``d_i`` of a sliding contact, is fixed. So

.. math:: \Phi^\star(\text{modes}, d) = \Phi_{kin}^\star(\text{modes}, d) + \Phi_{force}^\star(\text{modes}, d)

with two small QPs:

- **kinematic QP**, variables :math:`x_k = (\dot q, s_i)`: contact maintenance (eq. 20 with gap
  feedback) :math:`-B_{z,i}\dot q = \kappa\,\mathrm{gap}_i/\Delta t - a_{z,i}`; rolling
  :math:`v_{t,i} = a_{t,i} - B_{t,i}\dot q = 0`; sliding :math:`v_{t,i} = s_i d_i`, :math:`s_i \ge 0`;
  pure rolling also :math:`\omega_{z,i} = 0`; free slip (relaxed and unloaded contacts) no slip row;
  joint bounds; the objective terms on :math:`\dot q`, slip and spin, which are all quadratic in
  :math:`\dot q` through :math:`v_i = a_i - B_i\dot q`, :math:`\omega_i = c_i - D_i\dot q` (eq. 10);
- **force QP**, variables: edge weights :math:`\lambda_i \ge 0` of the friction pyramid (rolling; the
  circumscribed pyramid for the relaxation), the normal force :math:`F_{n,i} \ge 0` of a sliding contact
  with :math:`F_{t,i} = -\mu F_{n,i} d_i` (eq. 23 with the sign of ``docs/method.md``), nothing for an
  unloaded contact (:math:`F_i = 0`); dynamic equilibrium :math:`\sum_i W_i F_i = w` (eqs. 15-17 with
  inertia); the force bounds (eq. 31); the objective terms on the forces.

A user objective term or limit that couples the two (a non-zero block of ``H`` between :math:`\dot q`,
slip or spin and the forces, or a limit row that touches both) makes :meth:`SplitStep.separable` false
and the planner uses the joint QP instead.

Each part is solved by a verified active-set shortcut, started from the working set that the same part
and assignment had last time (this step or the previous one), and accepted only when the KKT conditions
of the whole part hold:

- kinematic QP (:func:`handplan.step.active_set.solve_active_set`): the shortcut; else ProxSuite (one
  warm-started QP object per assignment) and then DAQP, each answer's working set verified the same way;
  else the phase-1 least-squares QP decides infeasibility; when it finds the rows consistent only to
  within the primal tolerance (nearly dependent rows whose right-hand sides disagree by ~1e-9), the
  nearest consistent problem (the equalities shifted by the phase-1 slacks) is solved and verified
  (path ``"nearest"``);
- force QP (:func:`handplan.step.force_qp.solve_force_qp`, on the pyramids' faces): the shortcut; else a Farkas
  certificate (the cached one of the assignment, then non-negative least squares on the equilibrium in
  edge form: its residual ``r`` has :math:`A^T r \ge 0`, :math:`b^T r < 0`); else (compiled) the dual
  active-set method of Goldfarb and Idnani on the equilibrium's null space
  (:func:`handplan.step._kernels._force_dual`, path ``"dual"``: solved with its KKT conditions checked, or
  infeasible by a checked dual ray); else DAQP on the facet form (then the edge form), its faces verified;
  else the phase-1 QP.

The share of parts each path solved is counted in :attr:`SplitStep.stats`.

**Slip-direction derivatives.** With :math:`\theta_i` the angle of :math:`d_i`, the derivative of an
assignment's optimal value follows from the parts' multipliers (envelope theorem):
:math:`\partial\Phi^\star/\partial\theta_i = \lambda^T (\partial E/\partial\theta_i)\,x` over the rows
and objective entries that hold :math:`d_i` (the slip row pair of the kinematic QP, the force map of the
force QP).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import cast, overload

import numpy as np

from handplan.exceptions import HandplanError
from handplan.step import _kernels
from handplan.step.active_set import INF
from handplan.step.contact_modes import F_OUT, K_FREE, PURE_ROLL, RELAXED, ROLL, SLIDE, UNLOADED
from handplan.step.force_qp import facet_normals
from handplan.step.joint_qp import Prepared, StepQP, StepSolution, pyramid_edges
from handplan.step.split_force import (  # noqa: F401
    ForcePart,
    _farkas_holds,
    _farkas_vector,
    _wrench_certificate,
    floor_rows,
)
from handplan.step.split_kinematic import KinematicPart
from handplan.step.split_parts import (  # noqa: F401
    _BIG,
    _FORCE_ROLE,
    _KIN_ROLE,
    RELAXED_FACETS,
    PartSolution,
    _unit_rows,
    unloaded_directions,
)
from handplan.step.split_search import compiled_batch, compiled_search


class SplitStep(KinematicPart, ForcePart):
    """Evaluates mode assignments of a step through the split QPs (see the module docstring).

    Args:
        step_qp: The joint :class:`StepQP` (objectives, limits, friction, pyramid, gap gain, regularisation).
        use_proxsuite: Whether ProxSuite is the first fallback of the shortcut (the default solver); when
            false, DAQP is.
    """

    def __init__(self, step_qp: StepQP, use_proxsuite: bool = True):
        self.sq = step_qp
        self.use_proxsuite = use_proxsuite
        self._ws: dict = {}  # (part, key) -> (rows, bounds) working set
        self._prox: dict = {}  # (part, key, dims) -> proxqp object
        self._farkas: dict = {}  # force key -> Farkas vector
        self._bound_certs: dict = {}  # a contact bound's QP -> its Farkas vector (ForcePart._certified)
        self._bound_Y: dict = {}  # (a contact bound's QP, k, mu) -> its edge form (ForcePart._bound_edges)
        self._sector_Y: dict = {}  # (contact, k, mu) -> its sectors' edge forms side by side (ForcePart._sector_edges)
        self._force_static: dict = {}  # force roles -> (pyramid kinds, ray flags, sliding flags)
        self._static_last: tuple | None = None  # (objective and rows, what begin() takes from them alone)
        self._roles: dict = {}  # modes -> (kinematic roles, force roles, sliding, unloaded contacts)
        self._kin_tmpl: dict = {}  # kinematic roles -> their rows' template (split_kinematic._kin_template)
        #: ``[searches finished with points from the Python fallbacks, searches those sent to Python]``
        #: (:func:`handplan.step.split_search.compiled_search` uses its memo while the first keeps up)
        self.memo_record = [0, 0]
        self.memos: dict = {}  # (k, kinematic variables) -> a search's memo, reused (split_search._memo)
        #: Whether a force part that the faces do not decide goes to the dual active-set method
        #: (:func:`handplan.step._kernels._force_dual`, compiled) before the Python fallbacks (DAQP, phase 1)
        self.dual_method = True
        self.stats = {"shortcut": 0, "proxsuite": 0, "dual": 0, "daqp": 0, "nearest": 0, "certificate": 0,
                      "phase1": 0, "failed": 0}
        #: The QPs of the contact bounds (:meth:`surface_above` sectors and :meth:`zero_above`; bounds, not
        #: parts of an assignment), solved to optimality by DAQP or not
        self.stats_bounds = {"solved": 0, "certificate": 0, "unsolved": 0}
        self.prep = None  # type: ignore[assignment]  # a Prepared once begin() ran; the parts run after it
        #: ``on_part(record)`` after each part QP solved (benchmarks): ``kind``, ``roles``, ``qp``
        #: (:class:`handplan.step.backends.QPProblem`; the force QP in :meth:`force_problem` form), ``x``, ``status``,
        #: ``path``, ``seconds``. ``None`` (the default) costs nothing.
        self.on_part = None

    def reset(self) -> None:
        self.memo_record = [0, 0]
        self._ws.clear()
        self._prox.clear()
        self._farkas.clear()
        self._bound_certs.clear()

    # ------------------------------------------------------------------------------------------------
    @staticmethod
    def separable(prep: Prepared) -> bool:
        """Whether no objective term or limit couples :math:`\\dot q`, slip or spin with the forces."""
        st = prep.state
        f = st.force_slice
        # the kinematic variables are q' (before the forces) and slip and spin (after them): two slices
        Hy = prep.Hy
        if Hy[:f.start, f].any() or Hy[f.stop:, f].any():
            return False
        Cy = prep.Cy
        if Cy.shape[0]:
            touches_k = Cy[:, :f.start].any(axis=1) | Cy[:, f.stop:].any(axis=1)
            touches_f = Cy[:, f].any(axis=1)
            if np.any(touches_k & touches_f):
                return False
        return True

    def begin(self, prep: Prepared) -> None:
        r"""The step's data shared by every assignment: the kinematic objective over :math:`\dot q`
        (:math:`y_K = Y_K\dot q + y_{0K}` substituted), the force objective, the rows of each part."""
        st = prep.state
        k = st.k
        self.prep = prep
        f = st.force_slice
        static = self._static_step(prep)
        kin, Hkk, Hf, hf_scale, Hf_unit, Ck0, ly_k, uy_k, Cf, lf, uf = static
        sq = self.sq
        self.Hf = Hf
        self.cf = 0.0
        self.Cf, self.lf, self.uf = Cf, lf, uf
        # the force objective at unit curvature (as solve_force_qp scales it), for the compiled kernel
        self._hf_scale = hf_scale
        self._Hf_unit = Hf_unit
        self.qlo, self.qhi = prep.qdot_lower, prep.qdot_upper
        kern = _kernels.get("begin_data")
        if kern is not None:  # the same data in one compiled call (handplan.step._kernels._begin_data)
            nk = kin.shape[0]
            (self.Hq, self.gq, cq, self.Ck, self.lk, self.uk, self.gf, self._gf_unit, self.Bt, self.at, self.Dz,
             self.cz, self.maint, self.maint_rhs, self.Wstack, bad) = kern(
                prep.Yq, prep.y0, prep.gy, kin, np.int64(f.start), Hkk,
                Ck0 if Ck0 is not None else np.zeros((0, nk)), ly_k if ly_k is not None else np.zeros(0),
                uy_k if uy_k is not None else np.zeros(0), float(hf_scale), st.B, st.a, st.D, st.c, st.gap,
                float(sq.gap_gain), float(st.dt), st.wrench_map, self.qlo, self.qhi)
            self.cq = float(cq)
            self.bad_bounds = bool(bad)
        else:
            self._begin_numpy(prep, kin, Hkk, Ck0, ly_k, uy_k, hf_scale)
        self._pyramids(sq)
        self._perp: dict = {}
        # (ns, dual), ("force", dual) -> the compiled calls' step data (split_search._step_data)
        self.step_data: dict = {}
        self.cache_kin: dict = {}
        self.cache_force: dict = {}
        # this step's force data: force roles -> (pyramid kinds, ray flags, sliding flags, floorless); ("off",
        # held contacts) -> the range certificate's verdict; "scale" -> its scale; "floor" -> _has_floor;
        # "floored" -> floored(); the contact bounds: "bound_base", "zero_base" (their QPs' data),
        # ("surface", i) -> its sectors' values, ("zero", j) -> its value
        self._fstep: dict = {}
        self._kin_data: dict = {}
        self._sign_data = None
        self._no_rays = np.zeros((k, 3))
        self._no_cert = np.zeros(6)

    def _begin_numpy(self, prep: Prepared, kin: np.ndarray, Hkk: np.ndarray, Ck0: np.ndarray | None,
                     ly_k: np.ndarray | None, uy_k: np.ndarray | None, hf_scale: float) -> None:
        """:meth:`begin`'s per-step data without Numba (:func:`handplan.step._kernels._begin_data`'s formulas)."""
        st = prep.state
        n, k = st.n, st.k
        f = st.force_slice
        sq = self.sq
        Yk = prep.Yq[kin]
        y0k = prep.y0[kin]
        gk = prep.gy[kin]
        self.Hq = Yk.T @ Hkk @ Yk  # matmul's results are C-contiguous, as the kernels want them
        self.gq = Yk.T @ (Hkk @ y0k + gk)
        self.cq = float(0.5 * y0k @ Hkk @ y0k + gk @ y0k)
        self.gf = prep.gy[f]
        if Ck0 is not None and ly_k is not None and uy_k is not None and Ck0.shape[0]:
            shift = Ck0 @ y0k
            self.Ck = Ck0 @ Yk
            self.lk = np.where(ly_k > -_BIG, ly_k - shift, -INF)
            self.uk = np.where(uy_k < _BIG, uy_k - shift, INF)
        else:
            self.Ck = np.zeros((0, n))
            self.lk = self.uk = np.zeros(0)
        self._gf_unit = np.ascontiguousarray(self.gf / hf_scale)
        # the slip and spin maps of eq. 10 as the kernels read them (C-contiguous)
        self.Bt, self.at = np.ascontiguousarray(st.B[:, :2, :]), np.ascontiguousarray(st.a[:, :2])
        self.Dz, self.cz = np.ascontiguousarray(st.D[:, 2, :]), np.ascontiguousarray(st.c[:, 2])
        self.maint = -st.B[:, 2, :]
        self.maint_rhs = sq.gap_gain * st.gap / st.dt - st.a[:, 2]
        # (6, 3k): [W_1 ... W_k] (a copy, C-contiguous)
        self.Wstack = np.ascontiguousarray(st.wrench_map.transpose(1, 0, 2).reshape(6, 3 * k))
        self.bad_bounds = bool((self.qlo > self.qhi + 1e-12).any())

    def _static_step(self, prep: Prepared) -> tuple:
        """What ``begin`` takes from the objective and rows alone: kept while the step QP hands out the same
        read-only ``Hy``, ``Cy``, ``ly``, ``uy`` (``StepQP.prepare`` keeps them while no term or limit can
        change them), else made anew."""
        objs = (prep.Hy, prep.Cy, prep.ly, prep.uy)
        last = self._static_last
        if last is not None and all(a is b for a, b in zip(last[0], objs)) and \
                not any(a.flags.writeable for a in objs):
            return last[1]
        st = prep.state
        n, k = st.n, st.k
        f = st.force_slice
        kin = np.r_[0:n, n + 3 * k:st.ny]
        Hkk = prep.Hy[np.ix_(kin, kin)]
        Hf = prep.Hy[f, f]
        hs = float(np.max(np.abs(Hf), initial=0.0))
        hs = hs if hs > 0 else 1.0
        Ck0: np.ndarray | None
        if prep.Cy.shape[0]:
            touches_f = np.any(prep.Cy[:, f] != 0, axis=1)
            Ck0 = np.ascontiguousarray(prep.Cy[~touches_f][:, kin])  # C order, as the kernels are compiled for
            ly_k, uy_k = prep.ly[~touches_f], prep.uy[~touches_f]
            Cf = prep.Cy[touches_f][:, f]
            lf, uf = prep.ly[touches_f], prep.uy[touches_f]
        else:
            Ck0 = ly_k = uy_k = None
            Cf, lf, uf = np.zeros((0, 3 * k)), np.zeros(0), np.zeros(0)
        Cf = np.ascontiguousarray(Cf, dtype=float).reshape(-1, 3 * k)
        static = (kin, Hkk, Hf, hs, np.ascontiguousarray(Hf / hs), Ck0, ly_k, uy_k, Cf, lf, uf)
        self._static_last = (objs, static)
        return static

    def _pyramids(self, sq: StepQP) -> None:
        """The rolling (inscribed) and relaxation (circumscribed) pyramids with their facet normals, made
        once for the step QP's friction and facets (they do not change from step to step)."""
        key = (sq.mu, sq.facets, id(sq.E_in))
        if getattr(self, "_pyr_key", None) == key:
            return
        self._pyr_key = key
        self.pyr_in = (sq.E_in, facet_normals(sq.E_in)) if sq.mu > 0 else None
        # the relaxation's circumscribed pyramid: finer than the rolling one (a tighter bound costs nothing
        # here, the forces are the variables and only the facet checks grow)
        E_out = pyramid_edges(sq.mu, max(sq.facets, RELAXED_FACETS), outer=True)
        self.pyr_out = (E_out, facet_normals(E_out)) if sq.mu > 0 else None
        dummy = (np.zeros((3, 1)), np.zeros((1, 3)))
        pin, pout = self.pyr_in or dummy, self.pyr_out or dummy
        self._G = (None, np.ascontiguousarray(pin[0]), np.ascontiguousarray(pout[0]))
        self._Nn = (None, np.ascontiguousarray(pin[1]), np.ascontiguousarray(pout[1]))

    # ------------------------------------------------------------------------------------------------
    def solve(self, modes: Sequence[int], directions: np.ndarray | Sequence | None = None) -> StepSolution:
        """An assignment's step (the same as :meth:`StepQP.solve` on the joint QP)."""
        k = self.prep.state.k
        modes = tuple(int(m) for m in modes)
        kr, fr, sliding, unloaded = self.roles_of(modes)
        dirs = np.zeros((k, 2))
        if directions is not None:
            for i in sliding:
                d = np.asarray(directions[i], dtype=float)
                dirs[i] = d / math.sqrt(d.dot(d))  # np.linalg.norm's formula, without its checks
        fs = self.force(fr, dirs)
        if fs.status != "solved":
            return StepSolution(modes, dirs, fs.status, math.inf, None, None, None, None, None, None)
        ks = self.kinematic(kr, dirs)
        if ks.status != "solved":
            return StepSolution(modes, dirs, ks.status, math.inf, None, None, None, None, None, None)
        return self.assemble(modes, dirs, ks, fs, unloaded)

    def assemble(self, modes: tuple, dirs: np.ndarray, ks: PartSolution, fs: PartSolution,
                 unloaded: Sequence[int]) -> StepSolution:
        """The :class:`StepSolution` of solved parts: the joint velocities, the forces (k, 3), the slip and
        spin of every contact (eq. 10), and the slip direction of each unloaded contact (its slip's)."""
        st = self.prep.state
        k, n = st.k, st.n
        if not (ks.x is not None and fs.x is not None):  # solved parts have their solution
            raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                "(solved parts have their solution)")
        qdot = ks.x[:n]
        slip = self.at - (self.Bt.reshape(2 * k, n) @ qdot).reshape(k, 2)  # a_t - B_t q' (the step's copies)
        spin = self.cz - self.Dz @ qdot
        force = fs.x.reshape(k, 3)
        obj = ks.value + fs.value + self.prep.offset
        unloaded_directions(dirs, slip, unloaded)
        sol = StepSolution(modes, dirs, "solved", obj, qdot.copy(), force, slip, spin, None, (ks, fs))
        return sol

    def roles_of(self, modes: tuple) -> tuple:
        """``(kinematic roles, force roles, sliding contacts, unloaded contacts)`` of an assignment."""
        roles = self._roles.get(modes)
        if roles is None:
            roles = self._roles[modes] = (tuple(_KIN_ROLE[m] for m in modes), tuple(_FORCE_ROLE[m] for m in modes),
                                          [i for i, m in enumerate(modes) if m == SLIDE],
                                          [i for i, m in enumerate(modes) if m == UNLOADED])
        return roles

    def search(self, modes: tuple, L: Sequence[int], starts: list, th_slip: np.ndarray, scan: int,
               newton_iterations: int, kin_floor: float = -math.inf) -> tuple | None:
        """The slip-direction search of a loaded-sliding assignment compiled
        (:func:`handplan.step.split_search.compiled_search`; ``kin_floor``: a lower bound of its kinematic
        part at every angle), or ``None`` for the Python search."""
        return compiled_search(self, modes, L, starts, th_slip, scan, newton_iterations, kin_floor)

    def solve_many(self, assignments: list[tuple]) -> list[StepSolution] | None:
        """Assignments with no loaded sliding contact in compiled calls (eight assignments a call)
        (:func:`handplan.step.split_search.compiled_batch`), or ``None`` for :meth:`solve` one by one."""
        return compiled_batch(self, assignments)

    def variant_bound(self, modes: Sequence[int]) -> float:
        """A lower bound of every slip direction of an assignment with loaded (``SLIDE``) and unloaded
        contacts: free slip on both, the loaded contacts' forces in the circumscribed pyramid, none on the
        unloaded ones (``inf`` when even that is infeasible, ``-inf`` when a part failed: no bound)."""
        fr = tuple(F_OUT if m == SLIDE else _FORCE_ROLE[m] for m in modes)
        if UNLOADED in modes and self.on_part is None and fr not in self.cache_force and not self._has_floor():
            # the range certificate first, as the force part asks it (after the floor, which no force row
            # sets here), without building the part; its verdict cached as the part's would be
            if self.off_range_held(tuple(i for i, m in enumerate(modes) if m != UNLOADED)):
                self.stats["certificate"] += 1
                self.cache_force[fr] = PartSolution("infeasible", math.inf, None, None, "certificate")
                return math.inf
        kr = tuple(K_FREE if m in (SLIDE, UNLOADED, RELAXED) else _KIN_ROLE[m] for m in modes)
        z = np.zeros((len(modes), 2))
        fs = self.force(fr, z)
        if fs.status != "solved":  # infeasible bounds nothing; a failed part proves nothing
            return math.inf if fs.status == "infeasible" else -math.inf
        ks = self.kinematic(kr, z)
        if ks.status != "solved":
            return math.inf if ks.status == "infeasible" else -math.inf
        return ks.value + fs.value + self.prep.offset

    def floored(self) -> frozenset:
        """The contacts that cannot carry zero force this step: a force row that excludes zero (a force
        floor, :func:`floor_rows`) falls on that contact's force alone. Every assignment with one of them
        unloaded is infeasible (the force part's floor certificate, :meth:`_floorless_of`)."""
        out = self._fstep.get("floored")
        if out is None:
            found = set()
            rows = floor_rows(self.lf, self.uf) if self.Cf.shape[0] else ()
            k = self.prep.state.k
            for r in rows:
                support = np.flatnonzero(np.any(self.Cf[r].reshape(k, 3) != 0, axis=1))
                if len(support) == 1:
                    found.add(int(support[0]))
            out = self._fstep["floored"] = frozenset(found)
        return out

    def _has_floor(self) -> bool:
        """Whether a force row of this step excludes zero (a force floor: :meth:`_floorless_of` may then
        decide a part before its range certificate)."""
        has = self._fstep.get("floor")
        if has is None:
            has = self._fstep["floor"] = bool(len(floor_rows(self.lf, self.uf)))
        return has

    @overload
    def equilibrium_residual(self, modes: Sequence[int], thetas: np.ndarray,
                             jacobian: None = None) -> tuple[np.ndarray, int]: ...
    @overload
    def equilibrium_residual(self, modes: Sequence[int], thetas: np.ndarray,
                             jacobian: Sequence[int]) -> tuple[np.ndarray, int, np.ndarray]: ...

    def equilibrium_residual(self, modes: Sequence[int], thetas: np.ndarray, jacobian: Sequence[int] | None = None
                             ) -> tuple[np.ndarray, int] | tuple[np.ndarray, int, np.ndarray]:
        r"""The equilibrium's least-squares residual on the largest faces, and its deficit.

        With every rolling force free in :math:`\mathbb R^3`, every loaded sliding force on its ray
        :math:`F_{n,i}\,a_i(\theta_i)`, :math:`a_i = W_i(-\mu\cos\theta_i, -\mu\sin\theta_i, 1)`, and no
        force on unloaded contacts, the equilibrium has :math:`m` unknowns for 6 rows. When they have rank
        below 6 (the *deficit*; e.g. two loaded sliding contacts and one rolling: 5 unknowns) it holds
        only where the residual :math:`r(\theta)` vanishes, a manifold of the angles (a curve for two
        loaded contacts): the direction search must stay on it.

        With :math:`P_\perp` the projector off the rolling contacts' columns (fixed over the step),
        :math:`B = P_\perp [a_i]`, :math:`c = B^+ P_\perp w`: :math:`r = P_\perp w - Bc` and
        :math:`\partial r/\partial\theta_i = -(I - BB^+)\,b_i' c_i - (B^+)^T e_i\,(b_i'^T r)` with
        :math:`b_i' = P_\perp\,\partial a_i/\partial\theta_i`.

        Args:
            jacobian: The contacts whose angles the Jacobian is wanted for (``None``: no Jacobian).

        Returns:
            ``(r, deficit)``, or ``(r, deficit, J)`` with ``J`` (6, len(jacobian)) when asked.
        """
        mu = self.sq.mu
        P, wp, rank, sl, sl_a = self._projector(modes)
        if not sl:
            r = wp.copy()
            return (r, 6 - rank, np.zeros((6, 0))) if jacobian is not None else (r, 6 - rank)
        kern = _kernels.get("eq_residual")
        if kern is not None:
            jac = np.asarray(jacobian if jacobian is not None else (), dtype=np.int64)
            r, rB, J = kern(P, wp, self.Wstack, float(mu), sl_a, np.asarray(thetas, dtype=float), jac,
                            jacobian is not None)
            return (r, 6 - rank - rB, J) if jacobian is not None else (r, 6 - rank - rB)
        c, s_ = np.cos(thetas[sl]), np.sin(thetas[sl])
        B = np.empty((6, len(sl)))
        for j, i in enumerate(sl):
            B[:, j] = self.Wstack[:, 3 * i:3 * i + 3] @ np.array([-mu * c[j], -mu * s_[j], 1.0])
        B = P @ B
        U, sv, Vt = np.linalg.svd(B, full_matrices=False)
        rB = int(np.sum(sv > 1e-12 * max(1.0, float(sv[0]) if len(sv) else 0.0)))
        Bp = (Vt[:rB].T / sv[:rB]) @ U[:, :rB].T
        coef = Bp @ wp
        r = wp - B @ coef
        deficit = 6 - rank - rB
        if jacobian is None:
            return r, deficit
        J = np.zeros((6, len(jacobian)))
        PB = B @ Bp
        for col, i in enumerate(jacobian):
            if i not in sl:
                continue
            j = sl.index(i)
            db = P @ (self.Wstack[:, 3 * i:3 * i + 3] @ np.array([mu * s_[j], -mu * c[j], 0.0]))
            J[:, col] = -(db - PB @ db) * coef[j] - Bp[j] * float(db @ r)
        return r, deficit, J

    def _projector(self, modes: Sequence[int]) -> tuple:
        r"""``(P, P w, rank, sliding contacts, the same as an array)`` of an assignment, made once a step:
        :math:`P_\perp` projects off the columns of its rolling (and relaxed) contacts, of that rank."""
        key = modes if type(modes) is tuple else tuple(int(m) for m in modes)
        proj = self._perp.get(key)
        if proj is None:
            # P depends on the held contacts alone: the loaded variants of a sliding set share it
            held = tuple(i for i, m in enumerate(key) if m in (ROLL, PURE_ROLL, RELAXED))
            sl = [i for i, m in enumerate(key) if m == SLIDE]
            proj = self._perp[key] = (*self.held_projection(held), sl, np.asarray(sl, dtype=np.int64))
        return proj

    def held_projection(self, held: tuple) -> tuple[np.ndarray, np.ndarray, int]:
        r"""``(P, P w, rank)`` of the contacts ``held``, made once a step: :math:`P_\perp` projects off their
        wrench columns :math:`W_i` (3 each), whose rank is counted by singular values above 1e-12 of the
        largest."""
        Pw = self._perp.get(("held", held))
        if Pw is not None:
            return Pw
        w = self.prep.state.wrench
        kern = _kernels.get("projector")
        if kern is not None:
            P, wp, rank = kern(self.Wstack, np.array(held, dtype=np.int64), w)
        elif held:
            U, sv, _ = np.linalg.svd(np.hstack([self.Wstack[:, 3 * i:3 * i + 3] for i in held]), full_matrices=True)
            rank = int(np.sum(sv > 1e-12 * max(float(sv[0]), 1e-300)))
            P = U[:, rank:] @ U[:, rank:].T
            wp = P @ w
        else:
            rank, P, wp = 0, np.eye(6), w.copy()
        Pw = self._perp[("held", held)] = (P, wp, int(rank))
        return Pw

    def project(self, modes: Sequence[int], L: Sequence[int], thetas: np.ndarray,
                iterations: int = 12) -> np.ndarray | None:
        r"""Gauss-Newton projection of the angles of the contacts ``L`` onto the manifold where the
        equilibrium holds (:math:`r(\theta) = 0`, :meth:`equilibrium_residual` with its analytic
        Jacobian; steps of at most 0.5 rad, ``lstsq`` with ``rcond`` 1e-10): the projected angles, or
        ``None`` when :math:`|r|` does not fall below :math:`10^{-13}\max(1, |w|)`."""
        idx = list(L)
        th = np.array(thetas, dtype=float)
        scale = max(1.0, float(np.linalg.norm(self.prep.state.wrench)))
        kern = _kernels.get("project")
        if kern is not None:
            P, wp, _, sl, sl_a = self._projector(modes)
            if not sl:  # nothing to project: the residual does not depend on the angles
                r, _ = self.equilibrium_residual(modes, th)
                return th if np.linalg.norm(r) <= 1e-13 * scale else None
            ok, th = kern(P, wp, self.Wstack, float(self.sq.mu), sl_a, th, np.asarray(idx, dtype=np.int64), scale,
                          iterations)
            return th if ok else None
        for _ in range(iterations):
            r, _, J = self.equilibrium_residual(modes, th, idx)
            if np.linalg.norm(r) <= 1e-14 * scale:
                return th
            step = np.linalg.lstsq(J, -r, rcond=1e-10)[0]
            n = float(np.max(np.abs(step)))
            if n > 0.5:
                step *= 0.5 / n
            th[idx] = th[idx] + step
        r, _ = self.equilibrium_residual(modes, th)
        return th if np.linalg.norm(r) <= 1e-13 * scale else None

    def gradient(self, sol: StepSolution) -> np.ndarray:
        """``d objective / d theta_i`` of a solved loaded-sliding assignment (k,)."""
        ks, fs = cast("tuple[PartSolution, PartSolution]", sol.solution)  # the split core's parts
        if not (ks.grad is not None and fs.grad is not None):  # solved parts have their gradients
            raise HandplanError("internal invariant broken: a bug in handplan, please report it "
                                "(solved parts have their gradients)")
        return ks.grad + fs.grad
