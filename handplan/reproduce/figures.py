"""The reproduction's figures: each case's (``figures/<case>/``, :mod:`handplan.plots`), the comparison
across cases (``figures/comparison/``) and the friction sweep (``figures/friction_sweep``)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from handplan import paper, plots
from handplan.reproduce.cases import CASES, REFERENCE_CASES, compared
from handplan.reproduce.claims import joint_velocity_cost


def _sweep_figure(sweep: list[dict], pure_cost: Callable[[int], float], outdir: Path,
                  formats: tuple[str, ...]) -> list[Path]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=plots.FIGSIZE, dpi=plots.DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots(1, 2)
    mu = np.array([s["mu"] for s in sweep])
    cost = np.array([s["cost"] for s in sweep])
    full = np.array([s["stopped"] is None for s in sweep])
    ax[0].plot(mu, cost, color="k", lw=1.2, label="general modes")
    ax[0].plot(mu[full], cost[full], "ko")
    if (~full).any():
        ax[0].plot(mu[~full], cost[~full], "o", mfc="white", mec="k", label="run stopped early (partial sum)")
        for s in sweep:
            if s["stopped"] is not None:
                ax[0].annotate(f"stopped at t = {s['stopped']['time']:g} s\n({s['stopped']['reason']})",
                               (s["mu"], s["cost"]), textcoords="offset points", xytext=(8, -24), fontsize=7)
    ref = np.array([pure_cost(s["steps"]) for s in sweep])
    ax[0].plot(mu, ref, color="0.5", ls="--", marker="s", ms=4,
               label=f"pure rolling (\u03bc = {paper.MU:g} plan), same steps")
    ax[0].set_xlabel("friction coefficient \u03bc [-]")
    ax[0].set_ylabel("\u03a3 |q\u0307|\u00b2 \u0394t [rad\u00b2/s]")
    ax[0].set_ylim(bottom=0)
    ax[0].grid(True, alpha=0.3)
    ax[0].legend(loc="best", fontsize=7)
    k = len(sweep[0]["share_per_finger"])
    for i in range(k):
        ax[1].plot(mu, [100 * s["share_per_finger"][i] for s in sweep], color=plots.finger_colour(i),
                   ls=plots.CASE_STYLES[i], marker="o", label=sweep[0]["fingers"][i])
    ax[1].plot(mu, [100 * s["sliding_share"] for s in sweep], color="k", lw=2, label="all contacts")
    ax[1].set_xlabel("friction coefficient \u03bc [-]")
    ax[1].set_ylabel("sliding contact-steps [%]")
    ax[1].set_ylim(-2, 102)
    ax[1].grid(True, alpha=0.3)
    ax[1].legend(loc="best", fontsize=7)
    fig.suptitle("Friction sweep: min-joint-velocity, general modes, floor 0 N", fontsize=11)
    return plots.save_figure(fig, outdir, "friction_sweep", formats)


def draw_figures(results: dict, sweep: list[dict], figdir: Path, formats: tuple[str, ...],
                 stage: Callable) -> list[Path]:
    """Every figure of the reproduction in ``figdir``; returns the files written."""
    written = []
    n_groups = len(CASES) + 2
    for k, case in enumerate(CASES, 1):
        r = results[case.key]
        if r.n_steps:
            kinds = ("joint_velocity",) if case.key in REFERENCE_CASES else None
            written += plots.plot_result(r, figdir / case.key, formats, label=case.label, kinds=kinds)
        stage("figures", k, n_groups, case.key)
    main = compared(results)
    by_key = {c.key: c for c in CASES}
    if len(main) > 1:
        written += plots.plot_comparison([results[k] for k in main], figdir / "comparison", formats,
                                         [by_key[k].label for k in main])
    stage("figures", n_groups - 1, n_groups, "comparison")
    pure = results["pure-rolling"]
    written += _sweep_figure(sweep, lambda n: joint_velocity_cost(pure, n), figdir, formats)
    stage("figures", n_groups, n_groups, "friction sweep")
    return written
