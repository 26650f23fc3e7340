r"""Figures of a plan, in the layout of the paper's section 6 and beyond it.

Every figure is drawn with matplotlib's object-oriented API on the Agg canvas (no display, no
``pyplot`` state) and saved in each requested format (PNG raster and SVG vector by default), all at
:data:`FIGSIZE` inches and :data:`DPI` dots per inch (PNG: :data:`FIGURE_PIXELS`).

Figures of one plan (:func:`plot_result`), file stems in brackets:

- ``object_velocity``: the object's angular velocity about the palm x-axis [rad/s] and its angular
  acceleration [rad/s^2] vs time [s] (the paper's Fig. 6);
- ``contact_force_finger_<k>``: x, y, z components of the force the fingertip applies on the object
  [N] vs time, one figure per finger (Figs. 7-9 for a min-force plan);
- ``joint_velocity_finger_<k>``: joint velocities [rad/s] vs time, one figure per finger
  (Figs. 10-18; the title names the objective and the contact modes);
- ``contact_paths``: each contact's path in the object's and in the fingertip's surface coordinates, one
  column of panels per finger (paths that coincide in coordinates stay visible);
- ``contact_modes``: timeline of the contact modes (roll, slide, pure roll);
- ``slip``: tangential slip speed [m/s] and spin [rad/s] per contact;
- ``friction_ratio``: :math:`|F_t| / (\mu F_n)` per contact, :math:`F_n = -F\cdot n_o` (1 is the
  friction cone's edge);
- ``gap_drift``: signed gap [m] and the re-anchoring drift of the integrated contact coordinates [m];
- ``grip`` (only when asked for, ``kinds=["grip"]``): each contact's normal force [N] and its distance
  from the friction cone's edge [N] (:mod:`handplan.results.stability`).

Comparison figures of several plans (:func:`plot_results`, folder ``comparison``):
joint velocities of the same finger across plans, contact-force magnitudes, the cumulative joint
velocity cost :math:`\int|\dot q|^2 dt` and the share of sliding contact-steps.

Colours: one per finger (:data:`FINGER_COLOURS`, contact ``i`` is finger ``i``), the same in every
figure of one plan; within a finger's figure, components and joints differ by line style and shade. In
comparison figures, one per plan (:data:`CASE_COLOURS`, a qualitative palette), with a line style and
marker per plan as a second cue; the sliding-share bars keep the fingers' colours.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Iterable, Sequence

import matplotlib
import matplotlib.lines
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure

from handplan.exceptions import HandplanError
from handplan.palette import MODE_COLOURS  # the mode timelines' colours, shared with the viewer
from handplan.results import Result, normal_force, read_result, sliding_share, sliding_share_per_contact
from handplan.geometry.surfaces import coordinates

#: One colour per finger (contact ``i`` uses ``FINGER_COLOURS[i % len]``): Okabe-Ito, colour-blind safe.
FINGER_COLOURS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9")
#: Their names, for captions.
FINGER_COLOUR_NAMES = ("blue", "vermilion", "bluish green", "reddish purple", "orange", "sky blue")
#: Line styles of the x, y, z force components.
COMPONENT_STYLES = ("-", "--", ":")
#: Line styles of a finger's joints (joint 1, 2, ...).
JOINT_STYLES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1, 1, 1)), (0, (1, 3)))
#: Colours of the plans in comparison figures (plan ``j`` uses ``CASE_COLOURS[j % len]``): a qualitative
#: palette (matplotlib's tab10 without its grey), distinct from one plan to the next; the line style and
#: marker (:data:`CASE_STYLES`, :data:`CASE_MARKERS`) are a second cue.
CASE_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#bcbd22", "#17becf")
#: Line styles of the plans in comparison figures.
CASE_STYLES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1, 1, 1)), (0, (3, 1, 1, 1)), (0, (1, 3)), (0, (8, 2)))
#: Markers of the plans in comparison figures (drawn about a dozen times along each line).
CASE_MARKERS = ("o", "s", "^", "v", "D", "x", "P", "*")
#: Size of every figure [in] and its resolution [dots per inch].
FIGSIZE = (8.0, 5.0)
DPI = 120
#: Size of every PNG [px] (width, height).
FIGURE_PIXELS = (int(round(FIGSIZE[0] * DPI)), int(round(FIGSIZE[1] * DPI)))
#: Drift below this [m] (rounding) is drawn at it on the log axis.
DRIFT_FLOOR = 1e-15
#: Formats :func:`plot_result` can write.
SUPPORTED_FORMATS = ("png", "svg", "pdf")

_GREEK = {"eta": "\u03b7", "xi": "\u03be", "alpha": "\u03b1", "beta": "\u03b2", "phi": "\u03c6",
          "theta": "\u03b8"}


class PlotError(HandplanError):
    """A figure cannot be drawn or saved (bad input, unknown format, unwritable folder)."""


# ----------------------------------------------------------------------------------------------------
# helpers
def finger_colour(i: int) -> str:
    """The colour of finger (contact) ``i`` in every figure."""
    return FINGER_COLOURS[i % len(FINGER_COLOURS)]


def _shade(colour, j: int, n: int):
    """Shade ``j`` of ``n`` of a colour: from darker (j = 0) to lighter, all recognisably the colour."""
    rgb = np.array(to_rgb(colour))
    if n <= 1:
        return tuple(rgb)
    f = -0.35 + 0.75 * j / (n - 1)  # -0.35 (darker) ... +0.4 (lighter)
    out = rgb * (1 + f) if f < 0 else rgb + (1 - rgb) * f
    return tuple(np.clip(out, 0, 1))


def load(result_or_path) -> Result:
    """A :class:`handplan.results.Result`, given one or the path of a ``handplan-result/1`` file.

    Raises:
        PlotError: For anything else.
        handplan.results.ResultFormatError: If the file cannot be read as a plan.
    """
    if isinstance(result_or_path, Result):
        return result_or_path
    if isinstance(result_or_path, (str, os.PathLike)):
        return read_result(result_or_path)
    raise PlotError(f"expected a handplan Result or the path of a handplan-result/1 .npz file, "
                    f"got {type(result_or_path).__name__}")


def _formats(formats) -> tuple:
    if isinstance(formats, str):
        formats = (formats,)
    try:
        out = tuple(str(f).lower().lstrip(".") for f in formats)
    except TypeError:
        raise PlotError(f"formats must be a sequence of file formats such as ('png', 'svg'), got {formats!r}") from None
    if not out:
        raise PlotError("no output format given: pass e.g. formats=('png', 'svg')")
    bad = [f for f in out if f not in SUPPORTED_FORMATS]
    if bad:
        raise PlotError(f"unsupported figure format(s) {', '.join(bad)}; choose from {', '.join(SUPPORTED_FORMATS)}")
    return tuple(dict.fromkeys(out))


def _outdir(outdir) -> Path:
    outdir = Path(outdir)
    if outdir.exists() and not outdir.is_dir():
        raise PlotError(f"{outdir}: exists and is not a folder; give a folder for the figures")
    try:
        outdir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise PlotError(f"{outdir}: cannot create the figure folder ({err.strerror or err})") from None
    return outdir


def _check(r: Result) -> None:
    if r.n_steps == 0:
        where = f"{r.path}: " if r.path else ""
        stop = r.stopped
        why = f" (it stopped at step 0: {stop.get('message', stop.get('reason'))})" if stop else ""
        raise PlotError(f"{where}the plan has no steps to plot{why}")


def objective_name(meta: dict) -> str:
    """The objective of a plan: its preset's name (``"min-force"``...) or its weighted terms."""
    from handplan.step.objectives import PRESETS

    terms = tuple((t.get("term"), float(t.get("weight", 1.0))) for t in meta.get("objective", []))
    for name, preset in PRESETS.items():
        if len(preset) == len(terms) and all(a == b[0] and abs(w - b[1]) <= 1e-12 * max(1.0, abs(w))
                                             for (a, w), b in zip(preset, terms)):
            return name
    if not terms:
        return "unknown objective"
    return " + ".join(f"{w:g}\u00b7|{t}|\u00b2" for t, w in terms)


def case_label(r: Result) -> str:
    """A short name of a plan's case: objective, contact modes, friction coefficient and (when the plan's
    ``meta.scenario`` gives it) the normal-force floor."""
    m = r.meta
    label = f"{objective_name(m)}, {m.get('modes', '?')} modes, \u03bc = {m.get('mu', float('nan')):g}"
    scenario = m.get("scenario") or {}
    floor = scenario.get("limits", {}).get("force_min") if isinstance(scenario.get("limits"), dict) else None
    if isinstance(floor, (int, float)):
        label += f", floor {floor:g} N"
    return label


def _finger_joints(r: Result) -> list[list[int]]:
    """Joint columns of each finger.

    From the names when every joint starts with its fingertip link's prefix (``finger1_tip`` ->
    ``finger1_``), else contiguous equal blocks when the joints split evenly; else every joint for
    every finger.
    """
    names = list(r.meta.get("joint_names", []))
    tips = [f.get("link", "") for f in r.meta.get("fingertips", [])]
    n, k = len(names), len(tips)
    groups = []
    for link in tips:
        prefix = link.rsplit("_", 1)[0] + "_" if "_" in link else link
        groups.append([j for j, name in enumerate(names) if prefix and name.startswith(prefix)])
    if sorted(j for g in groups for j in g) == list(range(n)):
        return groups
    if k and n % k == 0:
        m = n // k
        return [list(range(i * m, (i + 1) * m)) for i in range(k)]
    return [list(range(n)) for _ in range(k)]


def _joint_label(name: str, finger_link: str) -> str:
    prefix = finger_link.rsplit("_", 1)[0] + "_" if "_" in finger_link else ""
    return name[len(prefix):] if prefix and name.startswith(prefix) else name


def _steps(r: Result, y):
    """Step data (N rows) as a staircase over the state times (N+1): value i holds on [t_i, t_i+1)."""
    y = np.asarray(y)
    return r.t, np.concatenate((y, y[-1:]), axis=0)


def _min_span(ax, span: float, axis: str = "y") -> None:
    """Widen an axis to at least ``span`` (in data units), so rounding noise (1e-12 rad/s...) is not
    blown up to fill the panel; a range near zero is centred on zero."""
    get, set_ = (ax.get_ylim, ax.set_ylim) if axis == "y" else (ax.get_xlim, ax.set_xlim)
    lo, hi = get()
    if hi - lo < span:
        c = 0.5 * (lo + hi)
        if abs(c) < span:
            c = 0.0
        set_(c - 0.5 * span, c + 0.5 * span)


def _figure(nrows: int = 1, ncols: int = 1, **kw):
    fig = Figure(figsize=FIGSIZE, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


def _mark_stop(r: Result, axes) -> str:
    """Mark where a stopped run stopped; returns a title suffix."""
    stop = r.stopped
    if not stop:
        return ""
    t = stop.get("time", r.t[-1])
    for ax in np.ravel(axes):
        ax.axvline(t, color="#C00000", lw=1.0, ls="--", label="run stopped")
    return f"\n(stopped at step {stop.get('step')}, t = {t:g} s: {stop.get('reason')})"


def _finish(fig, title: str) -> Figure:
    fig.suptitle(title, fontsize=11)
    return fig


def _label(r: Result, label: str | None) -> str:
    return label if label else case_label(r)


def _contact_frames(r: Result):
    """Normal (N, k, 3) at the start of each step."""
    return r.object_normal[:-1]


# ----------------------------------------------------------------------------------------------------
# figures of one plan
def fig_object_velocity(r: Result, label: str | None = None) -> Figure:
    """The object's angular velocity about the palm x-axis [rad/s] and angular acceleration [rad/s^2]
    vs time [s] (the paper's Fig. 6), from ``object_twist`` and ``object_accel``."""
    _check(r)
    fig, ax = _figure(2, 1, sharex=True)
    t, w = _steps(r, r.object_twist[:, 3])
    ax[0, 0].plot(t, w, drawstyle="steps-post", color="k", label="\u03c9\u2093 (desired, per step)")
    for j, (c, name) in enumerate(((1, "y"), (2, "z"))):
        _, wj = _steps(r, r.object_twist[:, 3 + c])
        if np.max(np.abs(wj)) > 1e-9:
            ax[0, 0].plot(t, wj, drawstyle="steps-post", color="0.5", ls=COMPONENT_STYLES[j + 1],
                          label=f"\u03c9_{name}")
    ax[0, 0].set_ylabel("angular velocity [rad/s]")
    ax[0, 0].legend(loc="best", fontsize=8)
    _, a = _steps(r, r.object_accel[:, 3])
    ax[1, 0].plot(t, a, drawstyle="steps-post", color="k", label="\u03b1\u2093 (used in the dynamics)")
    ax[1, 0].set_ylabel("angular acceleration [rad/s\u00b2]")
    ax[1, 0].set_xlabel("time [s]")
    ax[1, 0].legend(loc="best", fontsize=8)
    for a_ in ax.ravel():
        a_.grid(True, alpha=0.3)
    suffix = _mark_stop(r, ax)
    return _finish(fig, f"Object velocity profile about the palm x-axis (paper Fig. 6)\n{_label(r, label)}{suffix}")


def fig_contact_forces(r: Result, finger: int, label: str | None = None) -> Figure:
    """Components x, y, z (palm frame) of the force finger ``finger`` applies on the object [N] vs time
    [s] (the paper's Figs. 7-9); the object's weight m g is drawn for reference."""
    _check(r)
    k = r.n_contacts
    if not 0 <= finger < k:
        raise PlotError(f"finger index {finger} out of range: the plan has {k} contacts (0..{k - 1})")
    name = r.finger_names[finger]
    colour = finger_colour(finger)
    fig, ax = _figure()
    ax = ax[0, 0]
    for c, comp in enumerate("xyz"):
        t, f = _steps(r, r.contact_force[:, finger, c])
        ax.plot(t, f, drawstyle="steps-post", color=_shade(colour, c, 3), ls=COMPONENT_STYLES[c], lw=1.6,
                label=f"F{comp}")
    mass = r.meta.get("object", {}).get("mass")
    g = np.linalg.norm(r.meta.get("gravity", [0, 0, -9.81]))
    if mass:
        ax.axhline(mass * g, color="0.6", lw=0.8, ls=(0, (6, 3)), label=f"object weight m g = {mass * g:.3g} N")
    ax.axhline(0.0, color="0.8", lw=0.6)
    _min_span(ax, 0.01)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("contact force on the object [N]")
    ax.grid(True, alpha=0.3)
    suffix = _mark_stop(r, [ax])
    ax.legend(loc="best", fontsize=8)
    return _finish(fig, f"Contact force of {name} (palm frame)\n{_label(r, label)}{suffix}")


def fig_joint_velocities(r: Result, finger: int, label: str | None = None) -> Figure:
    """Joint velocities [rad/s] of finger ``finger`` vs time [s] (the paper's Figs. 10-18)."""
    _check(r)
    k = r.n_contacts
    if not 0 <= finger < k:
        raise PlotError(f"finger index {finger} out of range: the plan has {k} contacts (0..{k - 1})")
    name = r.finger_names[finger]
    link = r.meta["fingertips"][finger].get("link", "")
    joints = _finger_joints(r)[finger]
    colour = finger_colour(finger)
    fig, ax = _figure()
    ax = ax[0, 0]
    for j, col in enumerate(joints):
        t, v = _steps(r, r.qdot[:, col])
        ax.plot(t, v, drawstyle="steps-post", color=_shade(colour, j, len(joints)), lw=1.6,
                ls=JOINT_STYLES[j % len(JOINT_STYLES)], label=_joint_label(r.meta["joint_names"][col], link))
    ax.axhline(0.0, color="0.8", lw=0.6)
    _min_span(ax, 0.01)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("joint velocity [rad/s]")
    ax.grid(True, alpha=0.3)
    suffix = _mark_stop(r, [ax])
    ax.legend(loc="best", fontsize=8)
    return _finish(fig, f"Joint velocities of {name}\n{_label(r, label)}{suffix}")


def _coord_labels(shape: str | None):
    (a, ua), (b, ub) = coordinates(shape)  # by the surface's ``shape`` in the plan's meta
    return f"{_GREEK.get(a, a)} [{ua}]", f"{_GREEK.get(b, b)} [{ub}]"


def fig_contact_paths(r: Result, label: str | None = None) -> Figure:
    """Each contact's path in surface coordinates, one column per finger (in its colour): on the object
    (``u_object``, e.g. cylinder :math:`\\eta` [rad] vs :math:`\\xi` [m]; top row) and on its fingertip
    (``u_finger``, sphere :math:`\\beta` vs :math:`\\alpha` [rad]; bottom row); a circle marks the
    start, a cross the end. Fingers whose paths share coordinates (three fingertips all at
    :math:`\\alpha = 0`) each have their own panels, so none hides another."""
    _check(r)
    k = r.n_contacts
    fig, ax = _figure(2, max(k, 1))
    obj_shape = r.meta.get("object", {}).get("shape")
    l0, l1 = _coord_labels(obj_shape)
    for i, name in enumerate(r.finger_names):
        c = finger_colour(i)
        top, bottom = ax[0, i], ax[1, i]
        u = r.u_object[:, i]
        top.plot(u[:, 1], u[:, 0], color=c, lw=1.6, label=name)
        top.plot(u[0, 1], u[0, 0], "o", color=c, mfc="none", ms=7)
        top.plot(u[-1, 1], u[-1, 0], "x", color=c, ms=7)
        _min_span(top, 0.05, "y")
        _min_span(top, 0.005, "x")
        top.set_xlabel(l1, fontsize=8)
        top.set_title(f"{name}", fontsize=10, color=c, fontweight="bold")
        shape = r.meta["fingertips"][i].get("surface", {}).get("shape")
        f0, f1 = _coord_labels(shape)
        u = r.u_finger[:, i]
        bottom.plot(u[:, 0], u[:, 1], color=c, lw=1.6, label=name)
        bottom.plot(u[0, 0], u[0, 1], "o", color=c, mfc="none", ms=7)
        bottom.plot(u[-1, 0], u[-1, 1], "x", color=c, ms=7)
        _min_span(bottom, 0.05, "x")
        _min_span(bottom, 0.05, "y")
        bottom.set_xlabel(f0, fontsize=8)
        if i == 0:
            top.set_ylabel(f"on the object ({obj_shape or 'surface'})\n{l0}", fontsize=8)
            bottom.set_ylabel(f"on the fingertip\n{f1}", fontsize=8)
        else:
            bottom.set_ylabel(f1, fontsize=8)
            top.set_ylabel(l0, fontsize=8)
    for a in ax.ravel():
        a.grid(True, alpha=0.3)
        a.margins(0.1)
        a.tick_params(labelsize=7)
    handles = [matplotlib.lines.Line2D([], [], color=finger_colour(i), lw=1.6, label=name)
               for i, name in enumerate(r.finger_names)]
    handles += [matplotlib.lines.Line2D([], [], color="k", marker="o", mfc="none", ls="none", label="start"),
                matplotlib.lines.Line2D([], [], color="k", marker="x", ls="none", label="end")]
    fig.legend(handles=handles, loc="outside lower center", fontsize=8, ncols=len(handles))
    stop = r.stopped
    suffix = f"\n(stopped at step {stop.get('step')}: {stop.get('reason')})" if stop else ""
    return _finish(fig, f"Contact paths in surface coordinates\n{_label(r, label)}{suffix}")


def fig_contact_modes(r: Result, label: str | None = None) -> Figure:
    """Timeline of each contact's mode (``meta.mode_names``: roll, slide, pure roll) vs time [s]."""
    _check(r)
    fig, ax = _figure()
    ax = ax[0, 0]
    names = r.mode_names
    k = r.n_contacts
    t = r.t
    used = set()
    for i in range(k):
        m = r.mode[:, i]
        start = 0
        for s in range(1, len(m) + 1):
            if s == len(m) or m[s] != m[start]:
                mode = names[m[start]] if 0 <= m[start] < len(names) else f"mode {m[start]}"
                ax.broken_barh([(t[start], t[s] - t[start])], (k - 1 - i - 0.35, 0.7),
                               facecolors=MODE_COLOURS.get(mode, "#FF00FF"), edgecolor="none")
                used.add(mode)
                start = s
    ax.set_yticks(range(k))
    ax.set_yticklabels(list(reversed(r.finger_names)))
    for tick, i in zip(ax.get_yticklabels(), reversed(range(k))):
        tick.set_color(finger_colour(i))
        tick.set_fontweight("bold")
    ax.set_ylim(-0.6, k - 0.4)
    ax.set_xlim(t[0], t[-1])
    ax.set_xlabel("time [s]")
    ax.set_ylabel("contact")
    from matplotlib.patches import Patch

    order = [n for n in names if n in used] + sorted(used - set(names))
    handles = [Patch(facecolor=MODE_COLOURS.get(n, "#FF00FF"), label=n) for n in order]
    suffix = _mark_stop(r, [ax])
    ax.legend(handles=handles, loc="upper right", fontsize=8, ncols=len(handles))
    ax.grid(True, axis="x", alpha=0.3)
    share = sliding_share(r)
    return _finish(fig, f"Contact modes (sliding: {100 * share:.1f} % of contact-steps)\n{_label(r, label)}{suffix}")


def tangential_slip(r: Result) -> np.ndarray:
    """Tangential slip speed |v_t| [m/s] per step and contact, (N, k): the slip velocity without its
    component along the object's normal at the start of the step."""
    v = r.slip_velocity
    n = _contact_frames(r)
    vt = v - np.sum(v * n, axis=2, keepdims=True) * n
    return np.linalg.norm(vt, axis=2)


def friction_ratio(r: Result, min_normal: float = 1e-6) -> np.ndarray:
    """:math:`|F_t| / (\\mu F_n)` per step and contact, (N, k), with :math:`F_n = -F\\cdot n_o` [N];
    ``nan`` where :math:`F_n <` ``min_normal`` [N] (an unloaded contact has no ratio)."""
    F = r.contact_force
    n = _contact_frames(r)
    Fn = normal_force(r)
    Ft = np.linalg.norm(F + Fn[..., None] * n, axis=2)
    mu = float(r.meta.get("mu", np.nan))
    with np.errstate(divide="ignore", invalid="ignore"):
        out = Ft / (mu * Fn)
    out[~(Fn >= min_normal)] = np.nan
    return out


def fig_slip(r: Result, label: str | None = None) -> Figure:
    """Tangential slip speed [m/s] and spin (relative angular velocity about the normal) [rad/s] of
    each contact vs time [s]."""
    _check(r)
    fig, ax = _figure(2, 1, sharex=True)
    vt = tangential_slip(r)
    for i, name in enumerate(r.finger_names):
        t, v = _steps(r, vt[:, i])
        ax[0, 0].plot(t, v, drawstyle="steps-post", color=finger_colour(i), lw=1.6, ls=CASE_STYLES[i % 8],
                      label=name)
        t, s = _steps(r, r.spin[:, i])
        ax[1, 0].plot(t, s, drawstyle="steps-post", color=finger_colour(i), lw=1.6, ls=CASE_STYLES[i % 8],
                      label=name)
    _min_span(ax[0, 0], 1e-4)
    _min_span(ax[1, 0], 0.01)
    ax[0, 0].set_ylabel("slip speed |v\u209c| [m/s]")
    ax[1, 0].set_ylabel("spin \u03c9_z [rad/s]")
    ax[1, 0].set_xlabel("time [s]")
    suffix = _mark_stop(r, ax)
    for a in ax.ravel():
        a.grid(True, alpha=0.3)
        a.legend(loc="best", fontsize=8)
    return _finish(fig, f"Slip speed and spin at each contact\n{_label(r, label)}{suffix}")


def fig_friction_ratio(r: Result, label: str | None = None) -> Figure:
    """Friction use :math:`|F_t|/(\\mu F_n)` [-] of each contact vs time [s]; 1 is the cone's edge
    (sliding), gaps are unloaded steps (:math:`F_n < 10^{-6}` N)."""
    _check(r)
    fig, ax = _figure()
    ax = ax[0, 0]
    ratio = friction_ratio(r)
    for i, name in enumerate(r.finger_names):
        t, v = _steps(r, ratio[:, i])
        ax.plot(t, v, drawstyle="steps-post", color=finger_colour(i), lw=1.6, ls=CASE_STYLES[i % 8], label=name)
    ax.axhline(1.0, color="k", lw=0.8, ls="--", label="cone edge (|F\u209c| = \u03bc F\u2099)")
    ax.set_ylim(bottom=0.0, top=max(1.1, float(np.nanmax(ratio)) * 1.05) if np.any(np.isfinite(ratio)) else 1.1)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("friction ratio |F\u209c| / (\u03bc F\u2099) [-]")
    ax.grid(True, alpha=0.3)
    suffix = _mark_stop(r, [ax])
    ax.legend(loc="best", fontsize=8)
    return _finish(fig, f"Friction use |F\u209c| / (\u03bc F\u2099) at each contact\n{_label(r, label)}{suffix}")


def fig_gap_drift(r: Result, label: str | None = None) -> Figure:
    """Signed gap between fingertip and object [m] (negative: penetration) and the drift between the
    contact coordinates integrated by Montana's equations and the re-anchored geometric contact [m]
    (``contact_drift``: object side solid, fingertip side dashed; log scale) vs time [s]."""
    _check(r)
    fig, ax = _figure(2, 1, sharex=True)
    for i, name in enumerate(r.finger_names):
        ax[0, 0].plot(r.t, r.gap[:, i], color=finger_colour(i), lw=1.6, ls=CASE_STYLES[i % 8], label=name)
    ax[0, 0].set_ylabel("gap [m]")
    ax[0, 0].ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    if "contact_drift" in r.arrays:
        drift = r.contact_drift
        for i, name in enumerate(r.finger_names):
            for side, ls in ((0, "-"), (1, "--")):
                t, d = _steps(r, drift[:, i, side])
                ax[1, 0].plot(t, np.maximum(d, DRIFT_FLOOR), drawstyle="steps-post", color=finger_colour(i), ls=ls,
                              lw=1.3)
        ax[1, 0].set_yscale("log")
        ax[1, 0].set_ylim(bottom=DRIFT_FLOOR / 2)
        ax[1, 0].plot([], [], color="k", ls="-", label="object side")
        ax[1, 0].plot([], [], color="k", ls="--", label="fingertip side")
        ax[1, 0].plot([], [], color="none", label=f"(drawn at {DRIFT_FLOOR:g} m when smaller)")
        ax[1, 0].legend(loc="best", fontsize=7)
    else:
        ax[1, 0].text(0.5, 0.5, "no contact_drift array in this plan", ha="center", va="center",
                      transform=ax[1, 0].transAxes)
    ax[1, 0].set_ylabel("contact drift [m]")
    ax[1, 0].set_xlabel("time [s]")
    suffix = _mark_stop(r, ax)
    ax[0, 0].legend(loc="best", fontsize=8)
    for a in ax.ravel():
        a.grid(True, alpha=0.3)
    return _finish(fig, f"Contact gap and re-anchoring drift\n{_label(r, label)}{suffix}")


def fig_grip(r: Result, label: str | None = None) -> Figure:
    """The grip (:mod:`handplan.results.stability`): each contact's normal force [N] and its distance from the
    friction cone's edge [N] (``cone_margin``) vs time [s], with the plan's ``limits.force_min`` and
    ``limits.grip_margin`` when set. Drawn only when asked for (kind ``grip``)."""
    _check(r)
    fig, ax = _figure(2, 1, sharex=True)
    grip = r.grip()
    for i, name in enumerate(r.finger_names):
        for row, key in ((0, "normal_force"), (1, "cone_margin")):
            t, v = _steps(r, grip[key][:, i])
            ax[row, 0].plot(t, v, drawstyle="steps-post", color=finger_colour(i), lw=1.6, ls=CASE_STYLES[i % 8],
                            label=name)
    lim = (r.meta.get("scenario") or {}).get("limits") or {}
    for row, key, text in ((0, "force_min", "limits.force_min"), (1, "grip_margin", "limits.grip_margin")):
        v = lim.get(key)
        if isinstance(v, (int, float)) and v > 0:
            ax[row, 0].axhline(float(v), color="k", lw=0.8, ls="--", label=f"{text} = {float(v):g} N")
    ax[0, 0].set_ylim(bottom=0.0)
    _min_span(ax[0, 0], 0.05)
    _min_span(ax[1, 0], 0.05)
    ax[0, 0].set_ylabel("normal force F\u2099 [N]")
    ax[1, 0].set_ylabel("cone margin [N]")
    ax[1, 0].set_xlabel("time [s]")
    suffix = _mark_stop(r, ax)
    for a in ax.ravel():
        a.grid(True, alpha=0.3)
        a.legend(loc="best", fontsize=8)
    return _finish(fig, f"Grip: normal force and distance from the friction cone's edge\n{_label(r, label)}{suffix}")


# ----------------------------------------------------------------------------------------------------
# comparison figures
def _case_marks(j: int, r: Result) -> dict:
    """Line style and markers of plan ``j`` in a comparison."""
    every = j % 5 + 1 + np.arange(12) * max(1, r.n_steps // 12)
    return {"ls": CASE_STYLES[j % len(CASE_STYLES)], "marker": CASE_MARKERS[j % len(CASE_MARKERS)], "ms": 4,
            "markevery": [int(i) for i in every if i <= r.n_steps], "mfc": "none"}


def case_colour(j: int) -> str:
    """The colour of plan ``j`` in every comparison figure."""
    return CASE_COLOURS[j % len(CASE_COLOURS)]


def fig_compare_joint_velocities(results: Sequence[Result], labels: Sequence[str], finger: int) -> Figure:
    """Joint velocities [rad/s] of one finger across plans: one panel per joint, one line style per plan."""
    for r in results:
        _check(r)
    r0 = results[0]
    joints = _finger_joints(r0)[finger]
    link = r0.meta["fingertips"][finger].get("link", "")
    ncols = 2 if len(joints) > 1 else 1
    nrows = int(np.ceil(len(joints) / ncols))
    fig, ax = _figure(nrows, ncols, sharex=True)
    n = len(results)
    for p, col in enumerate(joints):
        a = ax.ravel()[p]
        for j, (r, lab) in enumerate(zip(results, labels)):
            cols = _finger_joints(r)[finger]
            if p >= len(cols):
                continue
            t, v = _steps(r, r.qdot[:, cols[p]])
            a.plot(t, v, drawstyle="steps-post", color=case_colour(j), lw=1.3, label=lab, **_case_marks(j, r))
        _min_span(a, 0.01)
        a.set_title(_joint_label(r0.meta["joint_names"][col], link), fontsize=9)
        a.set_ylabel("joint velocity [rad/s]", fontsize=8)
        a.grid(True, alpha=0.3)
    for a in ax.ravel()[len(joints):]:
        a.set_visible(False)
    for a in ax[-1]:
        a.set_xlabel("time [s]")
    handles, labs = ax.ravel()[0].get_legend_handles_labels()
    fig.legend(handles, labs, loc="outside lower center", fontsize=7, ncols=min(3, n))
    return _finish(fig, f"Joint velocities of {r0.finger_names[finger]} across plans")


def fig_compare_force_norm(results: Sequence[Result], labels: Sequence[str]) -> Figure:
    """Magnitude of each finger's contact force [N] vs time [s] across plans (one panel per finger)."""
    for r in results:
        _check(r)
    k = results[0].n_contacts
    fig, ax = _figure(1, k, sharey=True)
    n = len(results)
    for i in range(k):
        a = ax[0, i]
        for j, (r, lab) in enumerate(zip(results, labels)):
            t, f = _steps(r, np.linalg.norm(r.contact_force[:, i], axis=1))
            a.plot(t, f, drawstyle="steps-post", color=case_colour(j), lw=1.3, label=lab, **_case_marks(j, r))
        a.set_title(results[0].finger_names[i], fontsize=10)
        a.set_xlabel("time [s]")
        a.grid(True, alpha=0.3)
    ax[0, 0].set_ylabel("|F| [N]")
    handles, labs = ax[0, 0].get_legend_handles_labels()
    fig.legend(handles, labs, loc="outside lower center", fontsize=7, ncols=min(3, n))
    return _finish(fig, "Contact force magnitude of each finger across plans")


def joint_velocity_cost(r: Result) -> np.ndarray:
    r"""Cumulative :math:`\int_0^t |\dot q|^2 dt` [rad^2/s] at the state times (N+1,)."""
    dt = np.diff(r.t)
    return np.concatenate(([0.0], np.cumsum(np.sum(r.qdot**2, axis=1) * dt)))


def fig_compare_joint_velocity_cost(results: Sequence[Result], labels: Sequence[str]) -> Figure:
    r"""Cumulative joint-velocity cost :math:`\int|\dot q|^2 dt` [rad^2/s] vs time [s] across plans."""
    for r in results:
        _check(r)
    fig, ax = _figure()
    ax = ax[0, 0]
    n = len(results)
    for j, (r, lab) in enumerate(zip(results, labels)):
        ax.plot(r.t, joint_velocity_cost(r), color=case_colour(j), lw=1.5, label=lab, **_case_marks(j, r))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("\u222b|q\u0307|\u00b2 dt [rad\u00b2/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=7)
    return _finish(fig, "Cumulative joint-velocity cost across plans")


def fig_compare_sliding(results: Sequence[Result], labels: Sequence[str]) -> Figure:
    """Share of steps [%] in which each finger slides, per plan (bars in the fingers' colours)."""
    for r in results:
        _check(r)
    fig, ax = _figure()
    ax = ax[0, 0]
    k = results[0].n_contacts
    x = np.arange(len(results))
    width = 0.8 / k
    for i in range(k):
        vals = [100 * sliding_share_per_contact(r)[i] if i < r.n_contacts else 0 for r in results]
        ax.bar(x - 0.4 + width * (i + 0.5), vals, width, color=finger_colour(i), label=results[0].finger_names[i])
    ax.set_xticks(x)
    ax.set_xticklabels(labels, rotation=20, ha="right", fontsize=7)
    ax.set_ylabel("sliding steps [% of the plan's steps]")
    ax.set_ylim(0, 105)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return _finish(fig, "Share of sliding steps per finger across plans")


# ----------------------------------------------------------------------------------------------------
# saving
def save_figure(fig: Figure, outdir, stem: str, formats=("png", "svg")) -> list[Path]:
    """Save ``fig`` as ``outdir/stem.<format>`` for each format; returns the paths written.

    SVG files are written without a date and with fixed element ids, so the same plan gives the same
    file.

    Raises:
        PlotError: For an unsupported format or an unwritable folder.
    """
    formats = _formats(formats)
    outdir = _outdir(outdir)
    if fig.get_layout_engine() is not None and len(formats) > 1:
        # lay the figure out once (constrained layout is most of the drawing time), then keep it for
        # every format
        fig.draw_without_rendering()
        fig.set_layout_engine("none")
    paths = []
    with matplotlib.rc_context({"svg.hashsalt": "handplan", "svg.fonttype": "path"}):
        for fmt in formats:
            path = outdir / f"{stem}.{fmt}"
            meta = {"svg": {"Date": None}, "pdf": {"CreationDate": None}}.get(fmt, {})
            try:
                fig.savefig(path, format=fmt, dpi=DPI, metadata=meta)
            except OSError as err:
                raise PlotError(f"{path}: cannot write the figure ({err.strerror or err})") from None
            paths.append(path)
    return paths


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_.") or "plan"


def finger_slug(name: str, i: int) -> str:
    """File-name part for a finger: ``"finger I"`` -> ``"I"``, else its index + 1."""
    m = re.fullmatch(r"\s*finger\s+(\S+)\s*", name, flags=re.I)
    return m.group(1) if m else str(i + 1)


#: Kinds of figure of one plan, in order (``kind`` or ``kind_finger_<k>`` is the file stem).
FIGURE_KINDS = ("object_velocity", "contact_force", "joint_velocity", "contact_paths", "contact_modes", "slip",
                "friction_ratio", "gap_drift")
#: Kinds drawn only when asked for (``kinds=[...]``): ``grip`` (:func:`fig_grip`).
OPTIONAL_KINDS = ("grip",)


def figures(r: Result, label: str | None = None, kinds: Iterable[str] | None = None) -> dict:
    """The figures of one plan, ``{file stem: Figure}`` (see the module docstring).

    Args:
        r: The plan.
        label: Name of the case in the titles.
        kinds: Kinds of :data:`FIGURE_KINDS` to draw (default all), or of :data:`OPTIONAL_KINDS` (drawn only
            when named); ``contact_force`` and ``joint_velocity`` give one figure per finger.

    Raises:
        PlotError: An unknown kind, or a plan with no steps.
    """
    kinds = FIGURE_KINDS if kinds is None else tuple([kinds] if isinstance(kinds, str) else kinds)
    bad = [k for k in kinds if k not in FIGURE_KINDS + OPTIONAL_KINDS]
    if bad:
        raise PlotError(f"unknown figure kind(s) {', '.join(map(str, bad))}; choose from "
                        f"{', '.join(FIGURE_KINDS + OPTIONAL_KINDS)}")
    _check(r)
    single = {"object_velocity": fig_object_velocity, "contact_paths": fig_contact_paths,
              "contact_modes": fig_contact_modes, "slip": fig_slip, "friction_ratio": fig_friction_ratio,
              "gap_drift": fig_gap_drift, "grip": fig_grip}
    per_finger = {"contact_force": fig_contact_forces, "joint_velocity": fig_joint_velocities}
    out = {}
    for kind in FIGURE_KINDS + OPTIONAL_KINDS:
        if kind not in kinds:
            continue
        if kind in single:
            out[kind] = single[kind](r, label)
        else:
            for i, name in enumerate(r.finger_names):
                out[f"{kind}_finger_{finger_slug(name, i)}"] = per_finger[kind](r, i, label)
    return out


def plot_result(result_or_path, outdir, formats: Iterable[str] = ("png", "svg"), label: str | None = None,
                prefix: str = "", kinds: Iterable[str] | None = None) -> list[Path]:
    """Draw and save every figure of one plan.

    Args:
        result_or_path: A :class:`handplan.results.Result` or the path of a ``handplan-result/1`` file.
        outdir: Folder for the figures (created if needed).
        formats: File formats (of :data:`SUPPORTED_FORMATS`), each figure saved in each.
        label: Name of the case in the titles (default: objective, modes and friction from ``meta``).
        prefix: Prepended to every file name.
        kinds: Only these kinds of figure (:data:`FIGURE_KINDS`; default all).

    Returns:
        The files written, in order.

    Raises:
        PlotError: Bad argument, unsupported format or kind, a plan with no steps, an unwritable folder.
        handplan.results.ResultFormatError: If the file is not a readable plan.
    """
    r = load(result_or_path)
    formats = _formats(formats)
    outdir = _outdir(outdir)
    paths = []
    for stem, fig in figures(r, label, kinds).items():
        paths += save_figure(fig, outdir, prefix + stem, formats)
    return paths


def plot_results(paths: Sequence, outdir, formats: Iterable[str] = ("png", "svg"),
                 labels: Sequence[str] | None = None) -> list[Path]:
    """Figures of several plans: each plan's figures in its own subfolder (named after its file, or
    ``plan_<i>`` for an in-memory result; names made unique), and comparison figures in
    ``outdir/comparison`` when there are two plans or more.

    Args:
        paths: Plans (paths of ``handplan-result/1`` files or :class:`Result` objects).
        outdir: Folder for the figures (created if needed).
        formats: File formats, each figure saved in each.
        labels: Name of each plan in titles and legends (default: from its ``meta``).

    Returns:
        The files written, in order.

    Raises:
        PlotError: No plans, labels of the wrong length, bad format, unwritable folder, a plan with
            no steps, or plans with different numbers of contacts.
        handplan.results.ResultFormatError: If a file is not a readable plan.
    """
    if isinstance(paths, (str, os.PathLike, Result)):
        paths = [paths]
    paths = list(paths)
    if not paths:
        raise PlotError("no plans given to plot")
    if labels is not None and len(labels) != len(paths):
        raise PlotError(f"{len(labels)} labels given for {len(paths)} plans")
    formats = _formats(formats)
    outdir = _outdir(outdir)
    results = [load(p) for p in paths]
    for r in results:
        _check(r)
    labels = list(labels) if labels is not None else [case_label(r) for r in results]
    folders, seen = [], set()
    for i, r in enumerate(results):
        base = _slug(r.path.stem) if r.path is not None else f"plan_{i + 1}"
        name, j = base, 2
        while name in seen or name == "comparison":
            name, j = f"{base}_{j}", j + 1
        seen.add(name)
        folders.append(name)
    if len(results) > 1:
        k = {r.n_contacts for r in results}
        if len(k) != 1:
            raise PlotError(f"cannot compare plans with different numbers of contacts ({sorted(k)})")
    written = []
    for r, folder, lab in zip(results, folders, labels):
        written += plot_result(r, outdir / folder, formats, label=lab)
    if len(results) > 1:
        # comparison legends: disambiguate equal labels
        legend = [lab if labels.count(lab) == 1 else f"{lab} [{folder}]" for lab, folder in zip(labels, folders)]
        written += plot_comparison(results, outdir / "comparison", formats, legend)
    return written


def plot_comparison(results: Sequence, outdir, formats: Iterable[str] = ("png", "svg"),
                    labels: Sequence[str] | None = None) -> list[Path]:
    r"""Comparison figures of several plans in ``outdir``: ``joint_velocity_finger_<k>`` (one per
    finger, every plan), ``contact_force_norm``, ``joint_velocity_cost`` (:math:`\int|\dot q|^2 dt`)
    and ``sliding_share``.

    Args:
        results: Plans (:class:`Result` objects or paths).
        outdir: Folder for the figures (created if needed).
        formats: File formats.
        labels: Name of each plan in the legends (default: from its ``meta``).

    Returns:
        The files written.

    Raises:
        PlotError: No plans, labels of the wrong length, plans with different numbers of contacts,
            a plan with no steps, bad format, unwritable folder.
    """
    results = [load(r) for r in results]
    if not results:
        raise PlotError("no plans given to compare")
    if labels is not None and len(labels) != len(results):
        raise PlotError(f"{len(labels)} labels given for {len(results)} plans")
    for r in results:
        _check(r)
    k = {r.n_contacts for r in results}
    if len(k) != 1:
        raise PlotError(f"cannot compare plans with different numbers of contacts ({sorted(k)})")
    labels = list(labels) if labels is not None else [case_label(r) for r in results]
    formats = _formats(formats)
    written = []
    for i, name in enumerate(results[0].finger_names):
        written += save_figure(fig_compare_joint_velocities(results, labels, i), outdir,
                               f"joint_velocity_finger_{finger_slug(name, i)}", formats)
    written += save_figure(fig_compare_force_norm(results, labels), outdir, "contact_force_norm", formats)
    written += save_figure(fig_compare_joint_velocity_cost(results, labels), outdir, "joint_velocity_cost", formats)
    written += save_figure(fig_compare_sliding(results, labels), outdir, "sliding_share", formats)
    return written


__all__ = [
    "FINGER_COLOURS", "FINGER_COLOUR_NAMES", "MODE_COLOURS", "FIGSIZE", "DPI", "FIGURE_PIXELS", "SUPPORTED_FORMATS", "PlotError",
    "plot_result", "plot_results", "plot_comparison", "figures", "FIGURE_KINDS", "save_figure", "load", "case_label",
    "objective_name",
    "finger_colour", "case_colour", "CASE_COLOURS", "tangential_slip", "friction_ratio", "joint_velocity_cost",
    "fig_object_velocity", "fig_contact_forces", "fig_joint_velocities", "fig_contact_paths", "fig_contact_modes",
    "fig_slip", "fig_friction_ratio", "fig_gap_drift", "fig_compare_joint_velocities", "fig_compare_force_norm",
    "fig_compare_joint_velocity_cost", "fig_compare_sliding",
]
