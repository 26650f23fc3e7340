"""Settings of a MuJoCo replay and its error.

The defaults and why (``docs/simulation.md`` has the measurements behind them):

- ``timestep`` 2e-4 s: 25 MuJoCo steps per 5 ms plan step; well below the contact's time constant.
- ``solref`` (0.002 s, 1): a contact ten times stiffer than MuJoCo's default 0.02 s. On the paper's
  task with a 0.5 N floor, the default lets the fingertips sink up to 0.8 mm into the cylinder (the
  grasp's geometry is no longer the plan's, the top fingers lose contact and the object drops in the
  hold); at 2 ms they sink 0.03 mm.
- ``kp`` 30 N m/rad, ``kd`` 1 N m s/rad: a servo softer than the contact, so the force feedforward
  reaches the object instead of being absorbed by the servo fighting the fingertip's small sink into
  the object (the stiffer the servo, the more it absorbs; 1000 and above absorb it all).
- ``armature`` 1e-4 kg m^2 per joint: the reflected inertia of a geared motor; it also keeps the
  explicit servo stiffness stable on links of a few grams at this timestep.
- ``condim`` 3, elliptic cone: the plan's point contact with Coulomb friction.
- ``impratio`` 10: friction ten times stiffer than the normal contact. MuJoCo's friction is soft: a
  contact whose force lies near the cone's edge creeps (1-3 mm/s at ``impratio`` 1), and plans often put
  forces there (friction ratios 0.95-1 in the Allegro examples), so with MuJoCo's default 1 the grasp
  creeps apart in the hold; 10 is what MuJoCo's documentation suggests for manipulation with elliptic
  cones. A plan with finger gaiting needs more: at 10 the creep (about 0.1 mm/s at each contact) puts
  the ball 0.1 mm off the plan by the first touchdown, and the finger, planned to land at zero relative
  velocity, stops short of it; ``impratio`` 50-300 replay the full turn of
  ``examples/allegro_sphere_turn.toml`` (``docs/gaiting.md``, "MuJoCo replay").
- ``hold`` 0.2 s at the initial configuration with the initial forces fed forward, before the motion.
- ``drop_time`` 0.05 s: a contact lost for longer than this drops the object.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from handplan.exceptions import HandplanError

#: How the hand is driven: servos plus the planned forces as joint torques, or servos alone.
MODES = ("feedforward", "position")


class SimulationError(HandplanError):
    """A plan cannot be replayed (no steps, no forces to feed forward, a shape MuJoCo lacks, a bad
    setting)."""


@dataclass
class SimSettings:
    """How a plan is replayed in MuJoCo.

    Attributes:
        mode: ``"feedforward"`` (servos on q(t) with q'(t) as velocity reference, plus the planned contact
            forces as joint torques J^T F) or ``"position"`` (the servos alone).
        timestep: MuJoCo's timestep [s].
        kp: Servo stiffness [N m/rad].
        kd: Servo damping [N m s/rad] (a joint damping, integrated implicitly).
        armature: Rotor inertia added to each joint [kg m^2].
        solref: MuJoCo's contact (time constant [s], damping ratio).
        solimp: MuJoCo's contact impedance (dmin, dmax, width [m], midpoint, power).
        condim: Contact dimension (3: a friction cone, no torsional friction).
        cone: ``"elliptic"`` or ``"pyramidal"``.
        impratio: Ratio of frictional to normal impedance (elliptic cones).
        hold: Time held at the initial configuration before the motion [s].
        drop_time: A contact lost for longer than this is a drop [s].
        stop_error: The replay stops once the object is this far from the plan [m].
        slip_threshold: A contact's relative tangential speed above this is slip [m/s].
        hand_gravity_compensation: Compensate the weight of the hand's links (the plan ignores it).
    """

    mode: str = "feedforward"
    timestep: float = 2e-4
    kp: float = 30.0
    kd: float = 1.0
    armature: float = 1e-4
    solref: tuple = (0.002, 1.0)
    solimp: tuple = (0.9, 0.95, 0.001, 0.5, 2.0)
    condim: int = 3
    cone: str = "elliptic"
    impratio: float = 10.0
    hold: float = 0.2
    drop_time: float = 0.05
    stop_error: float = 0.03
    slip_threshold: float = 1e-3
    hand_gravity_compensation: bool = True

    def validate(self) -> SimSettings:
        """Check every value; returns ``self``.

        Raises:
            SimulationError: Naming the setting and its value.
        """
        if self.mode not in MODES:
            raise SimulationError(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        positive = {"timestep": self.timestep, "drop_time": self.drop_time, "stop_error": self.stop_error,
                    "slip_threshold": self.slip_threshold}
        non_negative = {"kp": self.kp, "kd": self.kd, "armature": self.armature, "hold": self.hold,
                        "impratio": self.impratio}
        for name, v in positive.items():
            if not (isinstance(v, (int, float)) and v > 0 and v < float("inf")):
                raise SimulationError(f"{name} must be a positive number, got {v!r}")
        for name, v in non_negative.items():
            if not (isinstance(v, (int, float)) and v >= 0 and v < float("inf")):
                raise SimulationError(f"{name} must be a number >= 0, got {v!r}")
        if len(self.solref) != 2 or not self.solref[0] > 0:
            raise SimulationError(f"solref is (time constant > 0 [s], damping ratio), got {self.solref!r}")
        if self.solref[0] < 2 * self.timestep:
            raise SimulationError(f"solref's time constant {self.solref[0]:g} s is below twice the timestep "
                                  f"({self.timestep:g} s): MuJoCo would stiffen it silently; lower the timestep")
        if len(self.solimp) != 5:
            raise SimulationError(f"solimp has 5 numbers, got {self.solimp!r}")
        if self.condim not in (1, 3, 4, 6):
            raise SimulationError(f"condim is 1, 3, 4 or 6, got {self.condim!r}")
        if self.cone not in ("elliptic", "pyramidal"):
            raise SimulationError(f"cone is 'elliptic' or 'pyramidal', got {self.cone!r}")
        return self

    def to_dict(self) -> dict:
        """Plain JSON values."""
        d = asdict(self)
        d["solref"], d["solimp"] = list(self.solref), list(self.solimp)
        return d
