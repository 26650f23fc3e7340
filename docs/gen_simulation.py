"""Measure the numbers of docs/simulation.md: every plan replayed in MuJoCo, both ways, and a sweep.

    python docs/gen_simulation.py            # rewrites the measured part of docs/simulation.md
    python docs/gen_simulation.py --print    # prints it instead

Plans (made here, in a temporary folder): every case of ``handplan reproduce``
(:data:`handplan.reproduce.CASES`), the paper's task again with normal-force floors of 0.2 and 0.5 N
and with a grip margin of 0.1 N (``limits.grip_margin``), and every example scenario
(``examples/*.toml``), with its own settings and with a 0.5 N floor. Each is
replayed by :func:`handplan.simulate` with force feedforward and with the position servos alone, at the
default settings (:class:`handplan.simulation.SimSettings`). Then the paper's rolling plan with a 0.5 N
floor, the Allegro cylinder and the ellipsoid with a 0.5 N floor (a sliding plan) are replayed with one
setting changed at a time (contact time constant,
servo gain, timestep, impedance ratio), and the general plans with small floors (the ones that slide)
are followed in detail. Everything between the two markers of docs/simulation.md is this script's
output; the text around it is written by hand from these numbers.

Takes about two minutes on two cores.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "simulation.md"
IMG = ROOT / "docs" / "img" / "simulation"
BEGIN = "<!-- begin: measured by docs/gen_simulation.py -->"
END = "<!-- end: measured by docs/gen_simulation.py -->"

#: A replay confirms a plan when the object is not dropped and stays this close to it ([m], [deg]).
CONFIRM_POSITION, CONFIRM_ORIENTATION = 2e-3, 3.0


def _plans(folder: Path) -> list[tuple[str, str, object]]:
    """``(key, description, Result)`` of every plan replayed."""
    import handplan
    from handplan import paper
    from handplan.reproduce import CASES

    out = []
    cases = [(c.key, c.objective, c.modes, c.force_min) for c in CASES]
    cases += [("rolling-min-force-floor-0.2", "min-force", "rolling", 0.2),
              ("rolling-min-force-floor-0.5", "min-force", "rolling", 0.5),
              ("pure-rolling-floor-0.5", "min-force", "pure-rolling", 0.5),
              ("min-joint-velocity-floor-0.5", "min-joint-velocity", "general", 0.5)]
    for key, objective, modes, floor in cases:
        r = paper.paper_planner(objective, modes, force_min=floor).run(out=folder / f"{key}.npz", on_stop="return")
        out.append((key, f"paper, {objective}, {modes}, floor {floor:g} N", r))
    for objective in ("min-force", "min-slip", "min-joint-velocity"):  # the grip margin (limits.grip_margin)
        key = f"{objective}-grip-margin-0.1"
        r = handplan.plan(out=folder / f"{key}.npz", overrides={
            "planner.objective": objective, "planner.modes": "general", "limits.grip_margin": 0.1})
        out.append((key, f"paper, {objective}, general, grip margin 0.1 N", r))
    for toml in sorted((ROOT / "examples").glob("*.toml")):
        if toml.stem.startswith("sweep"):
            continue
        scenario = handplan.Scenario.load(toml)
        for floor in (None, 0.5):
            s = scenario if floor is None else scenario.with_overrides({"limits.force_min": floor})
            key = toml.stem if floor is None else f"{toml.stem}-floor-{floor:g}"
            try:
                r = handplan.plan(s, out=folder / f"{key}.npz")
            except handplan.PlanningError as err:
                r = err.result
            out.append((key, f"{toml.name}, {s.planner.objective}, {s.planner.modes}, floor "
                        f"{s.limits.force_min:g} N", r))
    return out


def _plan_figures(r) -> tuple[float, float]:
    """The plan's smallest normal force [N] and largest friction ratio |F_t| / (mu F_n)."""
    N = -np.einsum("ikj,ikj->ik", r.contact_force, r.object_normal[:-1])
    return float(N.min()), float(_friction_ratio(r).max())


def _verdict(d: dict) -> str:
    if d["dropped"]:
        return "dropped"
    if d["position_error_max_m"] <= CONFIRM_POSITION and d["orientation_error_max_deg"] <= CONFIRM_ORIENTATION:
        return "**confirmed**"
    return "drifts"


def _drop(d: dict) -> str:
    if not d["dropped"]:
        return "-"
    # the plan's force on the lost contact has its own columns (drop_table)
    return d["drop"]["message"].split(" (more")[0].replace("lost contact at t = ", "lost at ")


def replay_table(plans) -> tuple[list[str], dict]:
    from handplan.simulation import simulate

    lines = ["| plan | objective, modes, floor | steps | min N [N] | max friction ratio | replay | max pos. err. [mm] "
             "| max orient. err. [deg] | final pos. err. [mm] | final orient. err. [deg] | tips overlap [mm] "
             "| least touching share | dropped | verdict |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    sims = {}
    for key, what, r in plans:
        if r is None or r.n_steps == 0:
            lines.append(f"| `{key}` | {what} | 0 | - | - | - | - | - | - | - | - | - | - | not planned |")
            continue
        nmin, ratio = _plan_figures(r)
        for mode in ("feedforward", "position"):
            sim = simulate(r, mode=mode)
            d = sim.summary_dict()
            sims[(key, mode)] = sim
            steps = f"{r.n_steps}" + ("" if not r.stopped else f" (stopped: {r.stopped['reason']})")
            lines.append(f"| `{key}` | {what} | {steps} | {nmin:.3g} | {ratio:.3f} | {mode} | "
                         f"{1e3 * d['position_error_max_m']:.3g} | {d['orientation_error_max_deg']:.3g} | "
                         f"{1e3 * d['final_position_error_m']:.3g} | {d['final_orientation_error_deg']:.3g} | "
                         f"{1e3 * d['fingertip_overlap_max_m']:.3g} | "
                         f"{min(c['contact_share'] for c in d['contacts']):.0%} | {_drop(d)} | {_verdict(d)} |")
            print(lines[-1], file=sys.stderr, flush=True)
    return lines, sims


def force_table(sims, keys) -> list[str]:
    lines = ["| plan | finger | plan N mean [N] | MuJoCo N mean [N] | mean abs. diff. [N] | max abs. diff. [N] |",
             "|---|---|---|---|---|---|"]
    for key in keys:
        d = sims[(key, "feedforward")].summary_dict()
        for c in d["contacts"]:
            lines.append(f"| `{key}` | {c['finger']} | {c['plan_normal_force_mean_N']:.3g} | "
                         f"{c['sim_normal_force_mean_N']:.3g} | {c['normal_force_error_mean_N']:.3g} | "
                         f"{c['normal_force_error_max_N']:.3g} |")
    return lines


def _friction_ratio(r) -> np.ndarray:
    """|F_t| / (mu F_n) of each step and contact, (N, k)."""
    F, n = r.contact_force, r.object_normal[:-1]
    N = -np.einsum("ikj,ikj->ik", F, n)
    Ft = np.linalg.norm(F + N[..., None] * n, axis=2)
    return Ft / (r.meta["mu"] * np.maximum(N, 1e-12))


def drop_table(plans, sims) -> list[str]:
    """Each feedforward drop: which finger, when, how well the object was tracked before, and where that
    finger's planned force was then (its normal force and its friction ratio)."""
    lines = ["| plan | finger lost | at [s] | max pos. err. before [mm] | max orient. err. before [deg] "
             "| plan N there [N] | plan friction ratio there | MuJoCo slip of that finger before [mm/s] |",
             "|---|---|---|---|---|---|---|---|"]
    for key, _, r in plans:
        sim = sims.get((key, "feedforward"))
        if sim is None or not sim.dropped or sim.drop["reason"] != "contact-lost":
            continue
        t = sim.drop["time"]
        finger, c = sim.drop["finger"], sim.drop["contact"]
        before = sim.valid & (sim.t < t - 1e-9)
        s = int(np.argmin(np.abs(sim.t - t)))
        i = sim.plan_step[s]
        err = 1e3 * np.nanmax(sim.position_error[before]) if before.any() else float("nan")
        ang = np.nanmax(sim.orientation_error[before]) if before.any() else float("nan")
        slip = 1e3 * np.nanmax(sim.slip_speed[before, c]) if before.any() else float("nan")
        lines.append(f"| `{key}` | {finger} | {t:.3f} | {err:.3g} | {ang:.3g} | {sim.plan_normal_force[s, c]:.3g} | "
                     f"{_friction_ratio(r)[i, c]:.3f} | {slip:.3g} |")
    return lines


def sweep_table(plans, keys, runs: dict | None = None) -> list[str]:
    """One setting changed at a time; ``runs`` (when given) collects ``{key: [(setting, value, is_default,
    summary)]}`` of the distinct settings (the defaults once)."""
    from handplan.simulation import SimSettings, simulate

    base = SimSettings()
    variations = [("solref", (v, 1.0), f"{v:g} s") for v in (0.0005, 0.001, 0.002, 0.005, 0.01, 0.02)]
    variations += [("kp", v, f"{v:g}") for v in (3.0, 10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0)]
    variations += [("timestep", v, f"{v:g} s") for v in (5e-5, 1e-4, 2e-4, 5e-4, 1e-3)]
    variations += [("impratio", v, f"{v:g}") for v in (1.0, 3.0, 10.0, 30.0, 100.0)]
    by_key = {k: r for k, _, r in plans}
    lines = ["| plan | setting | value | max pos. err. [mm] | max orient. err. [deg] | normal-force diff. mean [N] "
             "| deepest tip penetration [mm] | fastest slip where the plan rolls [mm/s] | least touching share "
             "| dropped |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for key in keys:
        for name, value, label in variations:
            s = SimSettings(**{name: value})
            if name == "timestep" and value * 2 > base.solref[0]:
                s.solref = (2 * value, 1.0)
                label += f" (solref {2 * value:g} s)"
            d = simulate(by_key[key], settings=s).summary_dict()
            is_default = getattr(base, name) == value
            if runs is not None and not (is_default and any(x[2] for x in runs.get(key, []))):
                runs.setdefault(key, []).append((name, value, is_default, d))
            diff = np.mean([c["normal_force_error_mean_N"] for c in d["contacts"]])
            depth = max(c["penetration_max_m"] for c in d["contacts"])
            slips = [c["slip_speed_max_when_rolling_m_s"] for c in d["contacts"]]
            slip = max((v for v in slips if v is not None), default=float("nan"))
            default = " (default)" if getattr(base, name) == value else ""
            lines.append(f"| `{key}` | {name} | {label}{default} | {1e3 * d['position_error_max_m']:.3g} | "
                         f"{d['orientation_error_max_deg']:.3g} | {diff:.3g} | {1e3 * depth:.3g} | "
                         f"{'-' if np.isnan(slip) else f'{1e3 * slip:.3g}'} | "
                         f"{min(c['contact_share'] for c in d['contacts']):.0%} | {_drop(d)} |")
            print(lines[-1], file=sys.stderr, flush=True)
    return lines


def sensitivity(plans, key: str, runs: list | None, n: int = 8) -> list[str]:
    """How robust one plan's outcome is: the sweep's distinct settings, and ``n`` replays at the defaults
    whose initial object position is moved by 1 nm in a random direction (the plan unchanged otherwise)."""
    import handplan
    from handplan.simulation import simulate

    r = dict((k, v) for k, _, v in plans)[key]
    rng = np.random.default_rng(15)
    nudged = []
    for _ in range(n):
        arrays = dict(r.arrays)
        pose = arrays["object_pose"].copy()
        v = rng.normal(size=3)
        pose[0, :3] += 1e-9 * v / np.linalg.norm(v)
        arrays["object_pose"] = pose
        nudged.append(simulate(handplan.Result(arrays, r.meta, r.path)).summary_dict())

    def span(values, fmt):
        lo, hi = fmt(min(values)), fmt(max(values))
        return lo if lo == hi else f"{lo}-{hi}"

    def describe(ds, what):
        kept = [d for d in ds if not d["dropped"]]
        touch = [min(c["contact_share"] for c in d["contacts"]) for d in ds]
        text = (f"- {what}: dropped in {len(ds) - len(kept)} of {len(ds)}; the least-touching fingertip touches "
                f"the object in {span(touch, lambda v: f'{100 * v:.0f}')} % of the motion's instants")
        if kept:
            text += (f"; where not dropped, tracked within "
                     f"{span([1e3 * d['position_error_max_m'] for d in kept], lambda v: f'{v:.2g}')} mm and "
                     f"{span([d['orientation_error_max_deg'] for d in kept], lambda v: f'{v:.2g}')}°")
        return text + "."

    out = [] if runs is None else [describe([d for *_, d in runs], f"`{key}`, the sweep's {len(runs)} distinct "
                                             "settings")]
    return out + [describe(nudged, f"`{key}`, {n} replays at the defaults, the object's initial position moved "
                                   "by 1 nm")]


def sliding_table() -> list[str]:
    """General min-joint-velocity plans of the paper's task with small floors: where they slide, what the
    sliding fingers do in MuJoCo."""
    from handplan import paper
    from handplan.simulation import simulate

    lines = ["| floor [N] | contact | planned slide share | first planned slide [s] | planned slip speed [mm/s] "
             "| touching while the plan slides | no slip while the plan slides | MuJoCo N after 20 ms of sliding [N] "
             "| plan N there [N] | dropped |", "|---|---|---|---|---|---|---|---|---|---|"]
    for floor in (0.05, 0.1, 0.2, 0.3):
        r = paper.paper_planner("min-joint-velocity", "general", force_min=floor).run(on_stop="return")
        sim = simulate(r)
        d = sim.summary_dict()
        slide = sim.planned_sliding
        names = r.finger_names
        any_slide = False
        for c in range(r.n_contacts):
            steps = np.flatnonzero(slide[:, c])
            if not len(steps):
                continue
            any_slide = True
            s0 = steps[0]
            speed = 1e3 * np.linalg.norm(r.slip_velocity[sim.plan_step[s0], c])
            during = slide[:, c] & sim.valid
            touching = sim.normal_force[during, c] > 0
            stick = sim.slip_speed[during, c][touching] <= sim.settings.slip_threshold
            stuck = f"{stick.mean():.0%}" if stick.size else "- (never touching)"
            later = min(s0 + 4, len(sim.t) - 1)
            n_sim = sim.normal_force[later, c]
            lines.append(f"| {floor:g} | {names[c]} | {d['contacts'][c]['planned_slide_share']:.0%} | "
                         f"{sim.t[s0]:.3f} | "
                         f"{speed:.3g} | {touching.mean():.0%} | {stuck} | "
                         f"{'-' if np.isnan(n_sim) else f'{n_sim:.3g}'} | {sim.plan_normal_force[later, c]:.3g} | "
                         f"{_drop(d)} |")
        if not any_slide:
            lines.append(f"| {floor:g} | (none) | 0% | - | - | - | - | - | - | {_drop(d)} |")
        print(lines[-1], file=sys.stderr, flush=True)
    return lines


def figures(sims) -> list[str]:
    IMG.mkdir(parents=True, exist_ok=True)
    out = []
    for key, mode in (("rolling-min-force-floor-0.5", "feedforward"), ("rolling-min-force", "feedforward"),
                      ("rolling-min-force-floor-0.5", "position")):
        files = sims[(key, mode)].plot(IMG / f"{key}-{mode}")
        for f in files:
            if f.stem == "sim_slip":  # nothing slips in these: not shown
                f.unlink()
            else:
                out.append(f.relative_to(ROOT / "docs").as_posix())
    return out


def render() -> str:
    with tempfile.TemporaryDirectory() as tmp:
        plans = _plans(Path(tmp))
        replay, sims = replay_table(plans)
        drops = drop_table(plans, sims)
        forces = force_table(sims, ["rolling-min-force-floor-0.5", "rolling-min-force", "allegro_cylinder",
                                    "allegro_sphere-floor-0.5"])
        runs: dict = {}
        sweep = sweep_table(plans, ["rolling-min-force-floor-0.5", "allegro_cylinder", "paper_ellipsoid-floor-0.5"],
                            runs)
        edge = sensitivity(plans, "paper_ellipsoid-floor-0.5", runs["paper_ellipsoid-floor-0.5"])
        for key in ("rolling-min-force-floor-0.5", "min-joint-velocity-grip-margin-0.1", "allegro_cylinder",
                    "allegro_sphere-floor-0.5"):
            edge += sensitivity(plans, key, None)
        sliding = sliding_table()
        figs = figures(sims)
    import mujoco

    from handplan.simulation import SimSettings

    s = SimSettings()
    parts = [BEGIN, "",
             f"Measured with MuJoCo {mujoco.__version__} at the defaults: timestep {s.timestep:g} s, solref "
             f"({s.solref[0]:g} s, {s.solref[1]:g}), impratio {s.impratio:g}, kp {s.kp:g} N m/rad, kd {s.kd:g} "
             f"N m s/rad, armature {s.armature:g} kg m², hold {s.hold:g} s, drop after {s.drop_time:g} s without "
             f"contact, replay stopped {1e3 * s.stop_error:g} mm off the plan. *Confirmed*: not dropped, within "
             f"{1e3 * CONFIRM_POSITION:g} mm and {CONFIRM_ORIENTATION:g}° of the plan all along. *min N*: the plan's "
             "smallest normal force on any contact over the motion; *max friction ratio*: its largest "
             "|F_t| / (μ F_n) (1: on the cone's edge); *tips overlap*: the deepest overlap of two fingertips "
             "(the plan does not model finger-finger contact); *least touching share*: the share of the motion's "
             "instants in which the least-touching fingertip touches the object.", "",
             "### Every plan, both ways", "", *replay, "",
             "### Where the feedforward replays drop", "", *drops, "",
             "### Normal forces, MuJoCo against the plan (feedforward, over the motion)", "", *forces, "",
             "### One setting changed at a time (feedforward)", "", *sweep, "",
             "### The general plans that slide (min-joint-velocity, paper's task, feedforward)", "", *sliding, "",
             "### How robust the verdicts are: the ellipsoid's sliding plan (0.5 N floor) and the confirmed "
             "rolling plans", "", *edge, "",
             "### Figures", ""]
    parts += [f"![{f}]({f})" for f in figs]
    parts += ["", END]
    return "\n".join(parts)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--print", action="store_true", help="print the measured part instead of writing the doc")
    args = p.parse_args(argv)
    text = render()
    if args.print:
        print(text)
        return 0
    doc = DOC.read_text()
    head, rest = doc.split(BEGIN, 1)
    tail = rest.split(END, 1)[1]
    DOC.write_text(head + text + tail)
    print(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
