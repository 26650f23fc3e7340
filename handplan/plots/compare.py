"""Comparison figures of several plans (:func:`plot_results`, :func:`plot_comparison`)."""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from handplan.plots.common import (
    CASE_COLOURS,
    CASE_MARKERS,
    CASE_STYLES,
    PlotError,
    _check,
    _figure,
    _finger_joints,
    _finish,
    _formats,
    _joint_label,
    _min_span,
    _outdir,
    _slug,
    _steps,
    active_sliding_share,
    case_label,
    contact_active,
    finger_colour,
    finger_slug,
    load,
    masked,
    save_figure,
)
from handplan.plots.plan import plot_result
from handplan.results import Result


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
    """Magnitude of each finger's contact force [N] vs time [s] across plans (one panel per finger); gaps
    where a plan releases the contact."""
    for r in results:
        _check(r)
    k = results[0].n_contacts
    fig, ax = _figure(1, k, sharey=True)
    n = len(results)
    for i in range(k):
        a = ax[0, i]
        for j, (r, lab) in enumerate(zip(results, labels)):
            t, f = _steps(r, masked(np.linalg.norm(r.contact_force[:, i], axis=1), contact_active(r)[:, i]))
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
    for j, (r, lab) in enumerate(zip(results, labels)):
        ax.plot(r.t, joint_velocity_cost(r), color=case_colour(j), lw=1.5, label=lab, **_case_marks(j, r))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("\u222b|q\u0307|\u00b2 dt [rad\u00b2/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=7)
    return _finish(fig, "Cumulative joint-velocity cost across plans")


def fig_compare_sliding(results: Sequence[Result], labels: Sequence[str]) -> Figure:
    """Share of steps [%] in which each finger slides, per plan (bars in the fingers' colours): of the
    steps its contact is held (all of them but a released contact's)."""
    for r in results:
        _check(r)
    fig, ax = _figure()
    ax = ax[0, 0]
    k = results[0].n_contacts
    x = np.arange(len(results))
    width = 0.8 / k
    for i in range(k):
        vals = [100 * active_sliding_share(r, per_contact=True)[i] if i < r.n_contacts else 0 for r in results]
        ax.bar(x - 0.4 + width * (i + 0.5), vals, width, color=finger_colour(i), label=results[0].finger_names[i])
    ax.set_xticks(x)
    ax.set_xticklabels(labels, rotation=20, ha="right", fontsize=7)
    ax.set_ylabel("sliding steps [% of the held steps]")
    ax.set_ylim(0, 105)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return _finish(fig, "Share of sliding steps per finger across plans")




def plot_results(paths: Sequence[Result | str | os.PathLike], outdir: str | os.PathLike,
                 formats: Iterable[str] = ("png", "svg"), labels: Sequence[str] | None = None) -> list[Path]:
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


def plot_comparison(results: Sequence[Result | str | os.PathLike], outdir: str | os.PathLike,
                    formats: Iterable[str] = ("png", "svg"), labels: Sequence[str] | None = None) -> list[Path]:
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
    plans = [load(r) for r in results]
    if not plans:
        raise PlotError("no plans given to compare")
    if labels is not None and len(labels) != len(plans):
        raise PlotError(f"{len(labels)} labels given for {len(plans)} plans")
    for r in plans:
        _check(r)
    k = {r.n_contacts for r in plans}
    if len(k) != 1:
        raise PlotError(f"cannot compare plans with different numbers of contacts ({sorted(k)})")
    labels = list(labels) if labels is not None else [case_label(r) for r in plans]
    formats = _formats(formats)
    written = []
    for i, name in enumerate(plans[0].finger_names):
        written += save_figure(fig_compare_joint_velocities(plans, labels, i), outdir,
                               f"joint_velocity_finger_{finger_slug(name, i)}", formats)
    written += save_figure(fig_compare_force_norm(plans, labels), outdir, "contact_force_norm", formats)
    written += save_figure(fig_compare_joint_velocity_cost(plans, labels), outdir, "joint_velocity_cost", formats)
    written += save_figure(fig_compare_sliding(plans, labels), outdir, "sliding_share", formats)
    return written
