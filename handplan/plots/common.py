"""Shared parts of the figures (:mod:`handplan.plots`): the colours, line styles and sizes, the plan's
checks, the axes helpers and the saving of a figure in each format."""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, Literal, overload

import matplotlib
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure

from handplan.exceptions import HandplanError
from handplan.folders import output_folder
from handplan.results import Result, read_result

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
#: Resolution of every figure [dots per inch].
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


def _shade(colour: str, j: int, n: int) -> tuple[float, ...]:
    """Shade ``j`` of ``n`` of a colour: from darker (j = 0) to lighter, all recognisably the colour."""
    rgb = np.array(to_rgb(colour))
    if n <= 1:
        return tuple(rgb)
    f = -0.35 + 0.75 * j / (n - 1)  # -0.35 (darker) ... +0.4 (lighter)
    out = rgb * (1 + f) if f < 0 else rgb + (1 - rgb) * f
    return tuple(np.clip(out, 0, 1))


def load(result_or_path: Result | str | os.PathLike) -> Result:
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


def _formats(formats: str | Iterable[str]) -> tuple:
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


def _outdir(outdir: str | os.PathLike) -> Path:
    return output_folder(outdir, PlotError, "figures")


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


def _steps(r: Result, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Step data (N rows) as a staircase over the state times (N+1): value i holds on [t_i, t_i+1)."""
    y = np.asarray(y)
    return r.t, np.concatenate((y, y[-1:]), axis=0)


def _min_span(ax: Axes, span: float, axis: str = "y") -> None:
    """Widen an axis to at least ``span`` (in data units), so rounding noise (1e-12 rad/s...) is not
    blown up to fill the panel; a range near zero is centred on zero."""
    get, set_ = (ax.get_ylim, ax.set_ylim) if axis == "y" else (ax.get_xlim, ax.set_xlim)
    lo, hi = get()
    if hi - lo < span:
        c = 0.5 * (lo + hi)
        if abs(c) < span:
            c = 0.0
        set_(c - 0.5 * span, c + 0.5 * span)


def _figure(nrows: int = 1, ncols: int = 1, **kw: Any) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=FIGSIZE, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


def _mark_stop(r: Result, axes: Any) -> str:  # axes: an array or a list of Axes
    """Mark where a stopped run stopped; returns a title suffix."""
    stop = r.stopped
    if not stop:
        return ""
    t = stop.get("time", r.t[-1])
    for ax in np.ravel(axes):
        ax.axvline(t, color="#C00000", lw=1.0, ls="--", label="run stopped")
    return f"\n(stopped at step {stop.get('step')}, t = {t:g} s: {stop.get('reason')})"


def _finish(fig: Figure, title: str) -> Figure:
    fig.suptitle(title, fontsize=11)
    return fig


def _label(r: Result, label: str | None) -> str:
    return label if label else case_label(r)


def _contact_frames(r: Result) -> np.ndarray:
    """Normal (N, k, 3) at the start of each step."""
    return r.object_normal[:-1]


# ----------------------------------------------------------------------------------------------------
# inactive contacts (finger gaiting, issue 17): what every reader of a plan (the figures, the viewer, the
# sweep table, the MuJoCo replay's measures) takes a released contact to be
#: Name of the mode of a released contact (``meta.mode_names``).
FREE_MODE = "free"


def contact_active(r: Result) -> np.ndarray:
    """Whether each contact is held in each step, booleans (N, k): :attr:`handplan.results.Result.active`
    (``docs/result-format.md``), the one place the readers of a plan take it from."""
    return r.active


def state_active(r: Result) -> np.ndarray:
    """Whether each contact touches the object at each state, booleans (N+1, k):
    :attr:`handplan.results.Result.state_active` (false at a state both of whose steps release the contact,
    where the state rows hold the closest points of a fingertip off the object, not a contact; true at the
    release and touchdown instants themselves)."""
    return r.state_active


def masked(values: np.ndarray, active: np.ndarray) -> np.ndarray:
    """``values`` as floats with NaN where ``active`` is false (a line drawn with gaps there)."""
    out = np.array(values, dtype=float)
    out[~np.asarray(active, dtype=bool)] = np.nan
    return out


def gait_events(r: Result) -> list[tuple[int, str, int]]:
    """The releases and touchdowns of a plan, ``[(contact, "release" | "touchdown", step)]`` in time order:
    a release at the first step a contact is not held, a touchdown at the first step it is held again
    (both at time ``t[step]``), from the ``active`` flags (:func:`contact_active`)."""
    a = contact_active(r)
    out = []
    for s in range(1, a.shape[0]):
        for i in range(a.shape[1]):
            if a[s - 1, i] != a[s, i]:
                out.append((i, "touchdown" if a[s, i] else "release", s))
    return out


def gait_count(r: Result) -> int:
    """Number of gaits of a plan: the entries of ``meta["gait"]`` when it has them, else the releases
    seen in its ``active`` flags (:func:`gait_events`)."""
    gaits = r.meta.get("gait")
    if isinstance(gaits, list):
        return len(gaits)
    return sum(1 for _, kind, _ in gait_events(r) if kind == "release")


@overload
def active_sliding_share(r: Result, per_contact: Literal[False] = ...) -> float: ...
@overload
def active_sliding_share(r: Result, per_contact: Literal[True]) -> np.ndarray: ...


def active_sliding_share(r: Result, per_contact: bool = False) -> float | np.ndarray:
    """Share of the held contact-steps in which the contact slides, in [0, 1] (0 without any): a
    released contact neither slides nor rolls. ``per_contact``: each contact's share of its own held
    steps, shape (k,). Equal to :func:`handplan.results.sliding_share` (per contact:
    ``sliding_share_per_contact``) for a plan without released contacts."""
    from handplan.results import sliding

    a = contact_active(r)
    s = sliding(r) & a
    if per_contact:
        n = a.sum(axis=0)
        return np.where(n > 0, s.sum(axis=0) / np.maximum(n, 1), 0.0)
    n = int(a.sum())
    return float(s.sum() / n) if n else 0.0


def released_spans(r: Result, contact: int) -> list[tuple[float, float]]:
    """The time spans [s] over which ``contact`` is released, ``[(t_release, t_touchdown)]`` (the end of
    the plan when it never touches down again)."""
    a = contact_active(r)[:, contact]
    out, start = [], None
    for s, held in enumerate(a):
        if not held and start is None:
            start = s
        elif held and start is not None:
            out.append((float(r.t[start]), float(r.t[s])))
            start = None
    if start is not None:
        out.append((float(r.t[start]), float(r.t[len(a)])))
    return out


#: Look of a released span in a finger's own figure (shaded) and of a release / touchdown line in the
#: figures of every finger (in the finger's colour).
RELEASED_SHADE = {"color": "0.88", "zorder": 0}
EVENT_STYLES = {"release": (0, (1, 2)), "touchdown": (0, (5, 2, 1, 2))}


def _mark_gaits(r: Result, axes: Any, contact: int | None = None) -> None:  # as _mark_stop
    """Mark the gaits on time axes: ``contact`` given, its released spans shaded ("released"); else a
    vertical line at each release (dotted) and touchdown (dash-dot) of every contact, in its colour.
    Nothing for a plan without released contacts."""
    for ax in np.ravel(axes):
        if contact is not None:
            for j, (t0, t1) in enumerate(released_spans(r, contact)):
                ax.axvspan(t0, t1, label="released (not touching)" if j == 0 else None, **RELEASED_SHADE)
            continue
        seen = set()
        for i, kind, s in gait_events(r):
            ax.axvline(float(r.t[s]), color=finger_colour(i), lw=0.9, ls=EVENT_STYLES[kind],
                       label=None if kind in seen else kind)
            seen.add(kind)



# ----------------------------------------------------------------------------------------------------
def _finish_finger(fig: Figure, ax: Any, r: Result, finger: int, title: str) -> Figure:
    """A one-finger figure's common end: grid, the finger's gaits and the stop marked, legend, title."""
    ax.grid(True, alpha=0.3)
    _mark_gaits(r, [ax], finger)
    suffix = _mark_stop(r, [ax])
    ax.legend(loc="best", fontsize=8)
    return _finish(fig, f"{title}{suffix}")


def _finish_panels(fig: Figure, ax: Any, r: Result, title: str) -> Figure:
    """A panel figure's common end: gaits and the stop marked, every panel gridded with its legend, the title
    (with the stop's suffix)."""
    _mark_gaits(r, ax)
    suffix = _mark_stop(r, ax)
    for a in ax.ravel():
        a.grid(True, alpha=0.3)
        a.legend(loc="best", fontsize=8)
    return _finish(fig, f"{title}{suffix}")


# saving
def save_figure(fig: Figure, outdir: str | os.PathLike, stem: str,
                formats: str | Sequence[str] = ("png", "svg")) -> list[Path]:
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
