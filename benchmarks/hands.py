"""Hands with 2 to 5 copies of the paper's finger around the paper's cylinder.

The paper's hand (``urdf/paper_hand.urdf``) has fingers I and II pressing on top of the cylinder at
``xi = +-0.02 m`` and finger III pushing from below at ``xi = 0``. Everything in that construction is
invariant along the cylinder's axis (palm x), so moving a finger's base along x by ``s`` moves its
contact to ``xi = s`` with the same joint angles. :func:`finger_hand` writes a URDF with the paper's
finger (same links, limits, joint frames) at any list of ``(side, xi)`` (``side`` ``"top"`` uses
fingers I/II's base height and Table 3 angles, ``"bottom"`` finger III's), with the same generator
as the paper hand (``urdf/build_paper_hand.py``, its ``BASES`` replaced).

Layouts used by the benchmark (:data:`LAYOUTS`):

- 2 contacts: one finger on top at ``xi = 0`` and one below at ``xi = 0`` (a pinch);
- 3 contacts: the paper's hand (fingers I, II on top at ``+-0.02``, III below at 0);
- 4 contacts: two on top at ``+-0.02``, two below at ``+-0.02``;
- 5 contacts: three on top at ``-0.04, 0, 0.04``, two below at ``+-0.02``.
"""

from __future__ import annotations

import hashlib
import importlib.util
import tempfile
from pathlib import Path

import numpy as np

from handplan.geometry.surfaces import Cylinder
from handplan.model.catalogue import urdf_dir
from handplan.model.hand import HandModel, distal_chart_rotation, sphere_fingertip
from handplan.model.motion import TrapezoidRotation
from handplan.model.objects import ObjectModel
from handplan.paper import (
    ACCELERATION_LIMIT,
    CYLINDER,
    DT,
    FORCE_MAX,
    FORCE_MIN,
    MU,
    PROFILE,
    Q0,
    STEPS,
    VELOCITY_LIMIT,
)
from handplan.planner import Planner, PlannerSettings
from handplan.step.limits import JointAccelerationLimit, JointPositionLimit, JointVelocityLimit, NormalForceLimit
from handplan.step.objectives import preset

#: Base (y, z) of a top finger (paper fingers I/II) and of a bottom finger (paper finger III) [m].
BASE_YZ = {"top": (-0.10715, 0.045755), "bottom": (-0.10715, -0.045757)}
#: Table 3 joint angles of a top and a bottom finger [rad] (wrapped to (-pi, pi]).
JOINTS = {"top": tuple(Q0[0:4]), "bottom": tuple(Q0[8:12])}
#: Finger layouts ``(side, xi)`` by number of contacts; 3 is the paper's hand.
LAYOUTS = {
    2: (("top", 0.0), ("bottom", 0.0)),
    3: (("top", 0.02), ("top", -0.02), ("bottom", 0.0)),
    4: (("top", 0.02), ("top", -0.02), ("bottom", 0.02), ("bottom", -0.02)),
    5: (("top", 0.04), ("top", 0.0), ("top", -0.04), ("bottom", 0.02), ("bottom", -0.02)),
}
TIP_RADIUS = 0.01


def _generator():
    spec = importlib.util.spec_from_file_location("_build_paper_hand", urdf_dir() / "build_paper_hand.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def finger_urdf(layout) -> str:
    """URDF text of a hand with the paper's finger at each ``(side, xi)`` of ``layout``."""
    gen = _generator()
    gen.BASES = {f"finger{i + 1}": (float(xi), *BASE_YZ[side]) for i, (side, xi) in enumerate(layout)}
    text = gen.build()
    return text.replace('<robot name="paper_hand">', f'<robot name="paper_finger_hand_{len(layout)}">')


def finger_hand(layout, folder: str | Path | None = None) -> tuple[HandModel, np.ndarray]:
    """The hand of ``layout`` (written to ``folder``, default a temporary folder) and its initial joints."""
    text = finger_urdf(layout)
    folder = Path(folder) if folder is not None else Path(tempfile.gettempdir()) / "handplan-bench-urdf"
    folder.mkdir(parents=True, exist_ok=True)
    digest = hashlib.sha256(text.encode()).hexdigest()[:10]
    path = folder / f"finger_hand_{len(layout)}_{digest}.urdf"
    if not path.is_file():
        path.write_text(text)
    rot = distal_chart_rotation([1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    tips = [sphere_fingertip(f"finger{i + 1}_tip", TIP_RADIUS, rotation=rot, name=f"finger {i + 1} ({side})")
            for i, (side, _) in enumerate(layout)]
    q0 = np.concatenate([JOINTS[side] for side, _ in layout])
    return HandModel(path, tips), q0


def contact_planner(k: int, objective: str = "min-joint-velocity", modes: str = "general",
                    enumerate_max: int = 5, solver="proxsuite", steps: int = STEPS,
                    force_min: float = FORCE_MIN) -> Planner:
    """The paper's task (object, motion, limits, settings of :func:`handplan.paper.paper_planner`) with
    the ``k``-finger hand of :data:`LAYOUTS` (``k = 3`` is the paper's hand, built the same way)."""
    hand, q0 = finger_hand(LAYOUTS[k])
    obj = ObjectModel(Cylinder(CYLINDER["radius"], CYLINDER["length"]), CYLINDER["mass"])
    limits = [JointPositionLimit(hand.lower, hand.upper), JointVelocityLimit(VELOCITY_LIMIT),
              JointAccelerationLimit(ACCELERATION_LIMIT), NormalForceLimit(force_min, FORCE_MAX)]
    settings = PlannerSettings(dt=DT, steps=steps, mu=MU, modes=modes, enumerate_max=enumerate_max)
    return Planner(hand, obj, TrapezoidRotation(**PROFILE), q0, preset(objective), limits, settings, solver)
