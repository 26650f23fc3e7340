"""Figures of a MuJoCo replay (:func:`plot_simulation`), on matplotlib's Agg canvas (no display).

- ``sim_object_error``: the object's position error [mm] and orientation error [deg] against the plan
  vs time [s] (the hold shaded);
- ``sim_normal_force``: each contact's normal force in MuJoCo (solid) and the plan's (dashed, with gaps
  where the plan releases the contact: finger gaiting) [N];
- ``sim_slip``: each contact's slip speed in MuJoCo [mm/s], the steps the plan slides shaded (yellow), and
  those it releases the contact (grey).

Colours: one per finger, as in the plan's figures (:data:`handplan.plots.FINGER_COLOURS`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from handplan.folders import output_folder
from handplan.plots import FINGER_COLOURS

if TYPE_CHECKING:
    from handplan.simulation.metrics import Simulation
from handplan.plots.common import RELEASED_SHADE, masked
from handplan.simulation.settings import SimulationError


def _shade_hold(ax: Axes, sim: Simulation) -> None:
    if sim.hold_samples:
        ax.axvspan(sim.t[0], 0.0, color="0.92", zorder=0, label="hold")


def _title(sim: Simulation) -> str:
    s = sim.settings
    name = Path(sim.result.path).stem if sim.result.path is not None else "plan"
    return f"{name}: {s.mode} replay (kp {s.kp:g}, solref {s.solref[0]:g} s)"


def plot_simulation(sim: Simulation, folder: str | os.PathLike) -> list[Path]:
    """Write the replay's figures (PNG) in ``folder``: the object's error, the normal forces against the
    plan's, each contact's slip; returns the files."""
    folder = output_folder(folder, SimulationError, "replay's figures")
    return [_save(draw(sim), sim, folder / name)
            for draw, name in ((_object_error, "sim_object_error.png"), (_normal_force, "sim_normal_force.png"),
                               (_slip, "sim_slip.png"))]


def _figure(height: float) -> Figure:
    fig = Figure(figsize=(7.0, height), dpi=120)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, sim: Simulation, path: Path) -> Path:
    """Title the figure's first axes with the replay, lay it out and write it to ``path``."""
    fig.axes[0].set_title(_title(sim), fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    return path


def _object_error(sim: Simulation) -> Figure:
    """The object's position and orientation error against the plan, the drop marked."""
    fig = _figure(5.0)
    t = sim.t
    a1, a2 = fig.subplots(2, 1, sharex=True)
    a1.plot(t, 1e3 * sim.position_error, color="#0072B2")
    a1.set_ylabel("position error [mm]")
    a2.plot(t, sim.orientation_error, color="#D55E00")
    a2.set_ylabel("orientation error [deg]")
    a2.set_xlabel("time [s] (0: the motion starts)")
    for ax in (a1, a2):
        _shade_hold(ax, sim)
        ax.grid(alpha=0.3)
    drop = sim.drop  # None unless sim.dropped
    if drop is not None:
        for ax in (a1, a2):
            ax.axvline(drop["time"], color="k", ls=":", label="dropped")
        a1.legend(loc="upper left", fontsize=8)
    return fig


def _normal_force(sim: Simulation) -> Figure:
    """Each contact's normal force in MuJoCo against the plan's (masked where the plan releases it)."""
    fig = _figure(4.5)
    t = sim.t
    ax = fig.subplots()
    plan = masked(sim.plan_normal_force, sim.planned_active)
    for c, name in enumerate(sim.result.finger_names):
        col = FINGER_COLOURS[c % len(FINGER_COLOURS)]
        ax.plot(t, sim.normal_force[:, c], color=col, label=f"{name} (MuJoCo)")
        ax.plot(t, plan[:, c], color=col, ls="--", label=f"{name} (plan)")
    _shade_hold(ax, sim)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("normal force [N]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return fig


def _slip(sim: Simulation) -> Figure:
    """Each contact's slip speed in MuJoCo, where the plan slides or releases it shaded."""
    fig = _figure(4.5)
    t = sim.t
    names = sim.result.finger_names
    axes = np.atleast_1d(fig.subplots(len(names), 1, sharex=True))
    slide = sim.planned_sliding
    released = ~sim.planned_active
    for c, (ax, name) in enumerate(zip(axes, names)):
        col = FINGER_COLOURS[c % len(FINGER_COLOURS)]
        ax.fill_between(t, 0, 1, where=slide[:, c], transform=ax.get_xaxis_transform(), color="#F0E442",
                        alpha=0.5, label="plan slides")
        if released[:, c].any():
            ax.fill_between(t, 0, 1, where=released[:, c], transform=ax.get_xaxis_transform(),
                            color=RELEASED_SHADE["color"], label="plan releases it")
        ax.plot(t, 1e3 * sim.slip_speed[:, c], color=col, label=name)
        ax.axhline(1e3 * sim.settings.slip_threshold, color="0.5", ls=":", lw=0.8)
        ax.set_ylabel("slip [mm/s]", fontsize=8)
        ax.legend(fontsize=7, loc="upper right")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    return fig
