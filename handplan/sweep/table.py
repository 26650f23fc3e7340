"""The sweep's table (``sweep.csv``, ``sweep.parquet``) and its plots against each swept key
(:func:`sweep_figure`, :func:`plot_sweep`)."""

from __future__ import annotations

import csv
import math
import os
import re
import uuid
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from handplan.sweep.case import _atomic_write
from handplan.sweep.spec import Sweep, _canonical

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: The figures plotted against each swept key: (column, axis label).
PLOTTED = (("objective_total", "sum of objective"), ("qdot_sq_dt", "sum |qdot|² dt [rad²/s]"),
           ("force_sq_dt", "sum |F|² dt [N² s]"), ("sliding_share", "sliding share of contact-steps"))


# ------------------------------------------------------------------------------------------- the table


def _cell(v: object) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    if isinstance(v, (list, dict)):
        return _canonical(v)
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _write_csv(path: Path, columns: list, rows: list) -> None:
    def write(f: IO[str]) -> None:
        w = csv.writer(f)
        w.writerow(columns)
        for r in rows:
            w.writerow([_cell(r.get(c)) for c in columns])

    _atomic_write(path, write, newline="")


def _write_parquet(path: Path, columns: list, rows: list) -> bool:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False

    def column(values: list) -> Any:
        present = [v for v in values if v is not None]
        if present and all(isinstance(v, bool) for v in present):
            return pa.array(values, pa.bool_())
        if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
            return pa.array(values, pa.int64())
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
            return pa.array([None if v is None else float(v) for v in values], pa.float64())
        return pa.array([None if v is None else (v if isinstance(v, str) else _canonical(v)) for v in values],
                        pa.string())

    table = pa.table({c: column([r.get(c) for r in rows]) for c in columns})
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.part")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return True


# ------------------------------------------------------------------------------------------- plots


def _axes(sweep: Sweep) -> list:
    """The swept keys: those taking more than one value over the cases."""
    return [k for k in sweep.keys if len({_canonical(c.overrides.get(k)) for c in sweep.cases}) > 1]


#: A sweep panel's vertical axis spans at least this share of its values' magnitude, so that values
#: equal up to rounding (1e-16 relative) are drawn flat instead of zoomed into floating-point noise.
MIN_RELATIVE_SPAN = 0.05


def _sensible_axis(ax: Axes, rel: float = MIN_RELATIVE_SPAN) -> None:
    """Widen the panel's y-axis to at least ``rel`` times the largest |value| drawn (1 when all are
    0), centred on the data, with plain tick labels (no offset, no 17-digit ticks)."""
    from matplotlib.ticker import MaxNLocator, ScalarFormatter

    ys = [y for line in ax.get_lines() if line.get_transform() is ax.transData
          for y in np.asarray(line.get_ydata(), dtype=float) if np.isfinite(y)]
    if ys:
        lo, hi = min(ys), max(ys)
        span = max(rel * max(abs(lo), abs(hi)), 1e-300) if (lo or hi) else 1.0
        if hi - lo < span:
            c = 0.5 * (lo + hi)
            ax.set_ylim(c - 0.5 * span, c + 0.5 * span)
        else:
            pad = 0.05 * (hi - lo)
            ax.set_ylim(lo - pad, hi + pad)
    fmt = ScalarFormatter(useOffset=False)
    fmt.set_powerlimits((-3, 4))
    ax.yaxis.set_major_formatter(fmt)
    ax.yaxis.set_major_locator(MaxNLocator(nbins=6))


def sweep_figure(sweep: Sweep, rows: list, key: str) -> Figure:
    """The figure of swept key ``key``: the main figures (:data:`PLOTTED`) against it, one line per
    combination of the other swept keys (matplotlib's colour cycle), failed cases as red x marks on the
    horizontal axis; vertical axes span at least :data:`MIN_RELATIVE_SPAN` of their values."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    axes = _axes(sweep)
    by_id = {r["case_id"]: r for r in rows}
    xs = [c.overrides.get(key) for c in sweep.cases]
    numeric = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in xs)
    labels = list(dict.fromkeys(_cell(x) for x in xs))
    pos = (lambda x: float(x)) if numeric else (lambda x: float(labels.index(_cell(x))))
    others = [k for k in axes if k != key]
    groups: dict = {}
    for c in sweep.cases:
        label = ", ".join(f"{k.split('.')[-1]}={_cell(c.overrides.get(k))}" for k in others)
        groups.setdefault(label, []).append(c)
    fig = Figure(figsize=(10, 7), layout="constrained")
    FigureCanvasAgg(fig)
    panels = fig.subplots(2, 2, sharex=True).ravel()
    for ax, (col, ylabel) in zip(panels, PLOTTED):
        failed_x = []
        for label, cases in groups.items():
            pts = []
            for c in cases:
                r = by_id.get(c.case_id)
                if r is None:
                    continue
                if r["success"] and r.get(col) is not None:
                    pts.append((pos(c.overrides.get(key)), r[col]))
                elif not r["success"]:
                    failed_x.append(pos(c.overrides.get(key)))
            pts.sort()
            if pts:
                ax.plot(*zip(*pts), "o-", ms=4, label=label or None)
        if col == "sliding_share":
            ax.set_ylim(-0.03, 1.03)
        else:
            _sensible_axis(ax)
        if failed_x:
            ax.plot(failed_x, [0.0] * len(failed_x), "x", color="red", ms=8, mew=2, clip_on=False,
                    transform=ax.get_xaxis_transform(), label="failed")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if not numeric:
            ax.set_xticks(range(len(labels)), labels, rotation=20)
    for ax in panels[2:]:
        ax.set_xlabel(key)
    handles, names = panels[0].get_legend_handles_labels()
    if len(handles) > 1 and len(handles) <= 12:
        panels[0].legend(fontsize=8)
    fig.suptitle(f"{sweep.path.name}: sweep over {key} (successful cases)")
    return fig


def plot_sweep(sweep: Sweep, rows: list, outdir: str | os.PathLike) -> list:
    """One PNG per swept key (``sweep_<key>.png``, :func:`sweep_figure`): the main figures against that key.

    Cases that differ in other swept keys are drawn as separate lines; failed cases (not ``success``) are
    marked with a red x on the horizontal axis.

    Returns:
        The files written.
    """
    outdir = Path(outdir)
    files = []
    for key in _axes(sweep):
        path = outdir / f"sweep_{re.sub(r'[^A-Za-z0-9.+-]+', '_', key)}.png"
        sweep_figure(sweep, rows, key).savefig(path, dpi=110)
        files.append(path)
    return files
