"""Figures of one plan (:func:`plot_result`; the list in :mod:`handplan.plots`)."""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

import matplotlib
import matplotlib.lines
import numpy as np
from matplotlib.figure import Figure

from handplan.geometry.surfaces import coordinates
from handplan.palette import FREE_HATCH_COLOUR, mode_colour  # the mode timelines' colours, shared with the viewer
from handplan.plots.common import (
    _GREEK,
    CASE_STYLES,
    COMPONENT_STYLES,
    DRIFT_FLOOR,
    FREE_MODE,
    JOINT_STYLES,
    PlotError,
    _check,
    _contact_frames,
    _figure,
    _finger_joints,
    _finish,
    _finish_finger,
    _finish_panels,
    _formats,
    _joint_label,
    _label,
    _mark_gaits,
    _mark_stop,
    _min_span,
    _outdir,
    _shade,
    _steps,
    active_sliding_share,
    contact_active,
    finger_colour,
    finger_slug,
    gait_events,
    load,
    masked,
    save_figure,
    state_active,
)
from handplan.results import Result, normal_force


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
    [s] (the paper's Figs. 7-9); the object's weight m g is drawn for reference. Where the contact is
    released (finger gaiting) the lines have gaps and the span is shaded."""
    _check(r)
    k = r.n_contacts
    if not 0 <= finger < k:
        raise PlotError(f"finger index {finger} out of range: the plan has {k} contacts (0..{k - 1})")
    name = r.finger_names[finger]
    colour = finger_colour(finger)
    fig, ax = _figure()
    ax = ax[0, 0]
    held = contact_active(r)[:, finger]
    for c, comp in enumerate("xyz"):
        t, f = _steps(r, masked(r.contact_force[:, finger, c], held))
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
    return _finish_finger(fig, ax, r, finger, f"Contact force of {name} (palm frame)\n{_label(r, label)}")


def fig_joint_velocities(r: Result, finger: int, label: str | None = None) -> Figure:
    """Joint velocities [rad/s] of finger ``finger`` vs time [s] (the paper's Figs. 10-18); the spans
    over which its contact is released (finger gaiting) are shaded."""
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
    return _finish_finger(fig, ax, r, finger, f"Joint velocities of {name}\n{_label(r, label)}")


def _coord_labels(shape: str | None) -> tuple[str, str]:
    (a, ua), (b, ub) = coordinates(shape)  # by the surface's ``shape`` in the plan's meta
    return f"{_GREEK.get(a, a)} [{ua}]", f"{_GREEK.get(b, b)} [{ub}]"


def fig_contact_paths(r: Result, label: str | None = None) -> Figure:
    """Each contact's path in surface coordinates, one column per finger (in its colour): on the object
    (``u_object``, e.g. cylinder :math:`\\eta` [rad] vs :math:`\\xi` [m]; top row) and on its fingertip
    (``u_finger``, sphere :math:`\\beta` vs :math:`\\alpha` [rad]; bottom row); a circle marks the
    start, a cross the end. Fingers whose paths share coordinates (three fingertips all at
    :math:`\\alpha = 0`) each have their own panels, so none hides another. A released contact (finger
    gaiting) leaves a gap in its path, from its release (a triangle up) to its touchdown (a triangle
    down): the states in between hold the closest points of a fingertip off the object."""
    _check(r)
    k = r.n_contacts
    fig, ax = _figure(2, max(k, 1))
    obj_shape = r.meta.get("object", {}).get("shape")
    l0, l1 = _coord_labels(obj_shape)
    touching = state_active(r)
    events = gait_events(r)
    for i, name in enumerate(r.finger_names):
        c = finger_colour(i)
        top, bottom = ax[0, i], ax[1, i]
        u = masked(r.u_object[:, i], np.repeat(touching[:, i, None], 2, axis=1))
        top.plot(u[:, 1], u[:, 0], color=c, lw=1.6, label=name)
        top.plot(u[0, 1], u[0, 0], "o", color=c, mfc="none", ms=7)
        top.plot(u[-1, 1], u[-1, 0], "x", color=c, ms=7)
        mine = [(kind, s) for j, kind, s in events if j == i]
        for kind, s in mine:
            top.plot(u[s, 1], u[s, 0], "^" if kind == "release" else "v", color=c, ms=6)
        _min_span(top, 0.05, "y")
        _min_span(top, 0.005, "x")
        top.set_xlabel(l1, fontsize=8)
        top.set_title(f"{name}", fontsize=10, color=c, fontweight="bold")
        shape = r.meta["fingertips"][i].get("surface", {}).get("shape")
        f0, f1 = _coord_labels(shape)
        u = masked(r.u_finger[:, i], np.repeat(touching[:, i, None], 2, axis=1))
        bottom.plot(u[:, 0], u[:, 1], color=c, lw=1.6, label=name)
        bottom.plot(u[0, 0], u[0, 1], "o", color=c, mfc="none", ms=7)
        bottom.plot(u[-1, 0], u[-1, 1], "x", color=c, ms=7)
        for kind, s in mine:
            bottom.plot(u[s, 0], u[s, 1], "^" if kind == "release" else "v", color=c, ms=6)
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
    kinds = {kind for _, kind, _ in events}
    handles += [matplotlib.lines.Line2D([], [], color="k", marker=m, ls="none", label=kind)
                for kind, m in (("release", "^"), ("touchdown", "v")) if kind in kinds]
    fig.legend(handles=handles, loc="outside lower center", fontsize=8, ncols=len(handles))
    stop = r.stopped
    suffix = f"\n(stopped at step {stop.get('step')}: {stop.get('reason')})" if stop else ""
    return _finish(fig, f"Contact paths in surface coordinates\n{_label(r, label)}{suffix}")


def fig_contact_modes(r: Result, label: str | None = None) -> Figure:
    """Timeline of each contact's mode (``meta.mode_names``: roll, slide, pure roll, and free for a
    released contact, hatched) vs time [s]; the legend lists the modes the plan uses, the title the
    sliding share of the held contact-steps."""
    _check(r)
    fig, ax = _figure()
    ax = ax[0, 0]
    names = r.mode_names
    k = r.n_contacts
    t = r.t
    held = contact_active(r)
    used = set()
    for i in range(k):
        m = [FREE_MODE if not held[s, i] else names[c] if 0 <= c < len(names) else f"mode {c}"
             for s, c in enumerate(r.mode[:, i])]
        start = 0
        for s in range(1, len(m) + 1):
            if s == len(m) or m[s] != m[start]:
                mode = m[start]
                ax.broken_barh([(t[start], t[s] - t[start])], (k - 1 - i - 0.35, 0.7),
                               facecolors=mode_colour(mode), **_bar_style(mode))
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
    handles = [Patch(facecolor=mode_colour(n), label=n, **_bar_style(n)) for n in order]
    suffix = _mark_stop(r, [ax])
    ax.legend(handles=handles, loc="upper right", fontsize=8, ncols=len(handles))
    ax.grid(True, axis="x", alpha=0.3)
    share = active_sliding_share(r)
    held_note = " held" if not held.all() else ""
    return _finish(fig, f"Contact modes (sliding: {100 * share:.1f} % of{held_note} contact-steps)\n"
                        f"{_label(r, label)}{suffix}")


def _bar_style(mode: str) -> dict:
    """A mode bar's edge: none, but the free mode's hatch (a released contact reads as no contact)."""
    if mode == FREE_MODE:
        return {"edgecolor": FREE_HATCH_COLOUR, "hatch": "////", "linewidth": 0.0}
    return {"edgecolor": "none"}


def tangential_slip(r: Result) -> np.ndarray:
    """Tangential slip speed :math:`|v_t|` [m/s] per step and contact, (N, k): the slip velocity without its
    component along the object's normal at the start of the step."""
    v = r.slip_velocity
    n = _contact_frames(r)
    vt = v - np.sum(v * n, axis=2, keepdims=True) * n
    return np.linalg.norm(vt, axis=2)


def friction_ratio(r: Result, min_normal: float = 1e-6) -> np.ndarray:
    """:math:`|F_t| / (\\mu F_n)` per step and contact, (N, k), with :math:`F_n = -F\\cdot n_o` [N];
    ``nan`` where :math:`F_n <` ``min_normal`` [N] (an unloaded contact has no ratio) and where the contact is
    released (finger gaiting)."""
    F = r.contact_force
    n = _contact_frames(r)
    Fn = normal_force(r)
    Ft = np.linalg.norm(F + Fn[..., None] * n, axis=2)
    mu = float(r.meta.get("mu", np.nan))
    with np.errstate(divide="ignore", invalid="ignore"):
        out = Ft / (mu * Fn)
    out[~(Fn >= min_normal) | ~contact_active(r)] = np.nan
    return out


def fig_slip(r: Result, label: str | None = None) -> Figure:
    """Tangential slip speed [m/s] and spin (relative angular velocity about the normal) [rad/s] of
    each contact vs time [s]; a released contact's lines have gaps (its releases and touchdowns are
    marked by vertical lines in its colour)."""
    _check(r)
    fig, ax = _figure(2, 1, sharex=True)
    held = contact_active(r)
    vt = masked(tangential_slip(r), held)
    spin = masked(r.spin, held)
    for i, name in enumerate(r.finger_names):
        t, v = _steps(r, vt[:, i])
        ax[0, 0].plot(t, v, drawstyle="steps-post", color=finger_colour(i), lw=1.6, ls=CASE_STYLES[i % 8],
                      label=name)
        t, s = _steps(r, spin[:, i])
        ax[1, 0].plot(t, s, drawstyle="steps-post", color=finger_colour(i), lw=1.6, ls=CASE_STYLES[i % 8],
                      label=name)
    _min_span(ax[0, 0], 1e-4)
    _min_span(ax[1, 0], 0.01)
    ax[0, 0].set_ylabel("slip speed |v\u209c| [m/s]")
    ax[1, 0].set_ylabel("spin \u03c9_z [rad/s]")
    ax[1, 0].set_xlabel("time [s]")
    return _finish_panels(fig, ax, r, f"Slip speed and spin at each contact\n{_label(r, label)}")


def fig_friction_ratio(r: Result, label: str | None = None) -> Figure:
    """Friction use :math:`|F_t|/(\\mu F_n)` [-] of each contact vs time [s]; 1 is the cone's edge
    (sliding), gaps are unloaded steps (:math:`F_n < 10^{-6}` N) and released ones (their releases and
    touchdowns marked by vertical lines in the contact's colour)."""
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
    _mark_gaits(r, [ax])
    suffix = _mark_stop(r, [ax])
    ax.legend(loc="best", fontsize=8)
    return _finish(fig, f"Friction use |F\u209c| / (\u03bc F\u2099) at each contact\n{_label(r, label)}{suffix}")


def fig_gap_drift(r: Result, label: str | None = None) -> Figure:
    """Signed gap between fingertip and object [m] (negative: penetration) and the drift between the
    contact coordinates integrated by Montana's equations and the re-anchored geometric contact [m]
    (``contact_drift``: object side solid, fingertip side dashed; log scale) vs time [s]. A released
    contact's lines have gaps (its gap is then a clearance, not a contact's: ``gap`` in the file)."""
    _check(r)
    fig, ax = _figure(2, 1, sharex=True)
    touching = state_active(r)
    held = contact_active(r)
    for i, name in enumerate(r.finger_names):
        ax[0, 0].plot(r.t, masked(r.gap[:, i], touching[:, i]), color=finger_colour(i), lw=1.6,
                      ls=CASE_STYLES[i % 8], label=name)
    ax[0, 0].set_ylabel("gap [m]")
    ax[0, 0].ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    if "contact_drift" in r.arrays:
        drift = r.arrays["contact_drift"]
        for i in range(len(r.finger_names)):
            for side, ls in ((0, "-"), (1, "--")):
                t, d = _steps(r, masked(drift[:, i, side], held[:, i]))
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
    _mark_gaits(r, ax)
    suffix = _mark_stop(r, ax)
    ax[0, 0].legend(loc="best", fontsize=8)
    for a in ax.ravel():
        a.grid(True, alpha=0.3)
    return _finish(fig, f"Contact gap and re-anchoring drift\n{_label(r, label)}{suffix}")


def fig_grip(r: Result, label: str | None = None) -> Figure:
    """The grip (:mod:`handplan.results.stability`): each contact's normal force [N] and its distance from the
    friction cone's edge [N] (``cone_margin``) vs time [s], with the plan's ``limits.force_min`` and
    ``limits.grip_margin`` when set; a released contact's lines have gaps. Drawn only when asked for (kind
    ``grip``)."""
    _check(r)
    fig, ax = _figure(2, 1, sharex=True)
    grip = r.grip()
    held = contact_active(r)
    for i, name in enumerate(r.finger_names):
        for row, key in ((0, "normal_force"), (1, "cone_margin")):
            t, v = _steps(r, masked(grip[key][:, i], held[:, i]))
            ax[row, 0].plot(t, v, drawstyle="steps-post", color=finger_colour(i), lw=1.6, ls=CASE_STYLES[i % 8],
                            label=name)
    lim = (r.meta.get("scenario") or {}).get("limits") or {}
    for row, key, text in ((0, "force_min", "limits.force_min"), (1, "grip_margin", "limits.grip_margin")):
        bound = lim.get(key)
        if isinstance(bound, (int, float)) and bound > 0:
            ax[row, 0].axhline(float(bound), color="k", lw=0.8, ls="--", label=f"{text} = {float(bound):g} N")
    ax[0, 0].set_ylim(bottom=0.0)
    _min_span(ax[0, 0], 0.05)
    _min_span(ax[1, 0], 0.05)
    ax[0, 0].set_ylabel("normal force F\u2099 [N]")
    ax[1, 0].set_ylabel("cone margin [N]")
    ax[1, 0].set_xlabel("time [s]")
    return _finish_panels(fig, ax, r,
                          f"Grip: normal force and distance from the friction cone's edge\n{_label(r, label)}")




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


def plot_result(result_or_path: Result | str | os.PathLike, outdir: str | os.PathLike,
                formats: Iterable[str] = ("png", "svg"), label: str | None = None, prefix: str = "",
                kinds: Iterable[str] | None = None) -> list[Path]:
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
