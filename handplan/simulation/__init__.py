"""Replay a plan in MuJoCo and measure how well the engine confirms it (``docs/simulation.md``).

::

    import handplan

    sim = handplan.simulate("plan.npz")                 # or a handplan.Result
    print(sim.table()); sim.summary_dict()["dropped"]
    sim = handplan.simulate(result, mode="position", kp=300.0)

Modules: :mod:`~handplan.simulation.settings` (:class:`SimSettings`, the defaults and why),
:mod:`~handplan.simulation.model` (the MuJoCo model from the plan's URDF and meta),
:mod:`~handplan.simulation.drive` (servo references and the J^T F feedforward),
:mod:`~handplan.simulation.replay` (:func:`simulate`), :mod:`~handplan.simulation.metrics`
(:class:`Simulation`: errors, forces, slip, drops) and :mod:`~handplan.simulation.plots`.
MuJoCo is the optional extra ``sim`` (``pip install "handplan[sim]"``); without it :func:`simulate`
raises :class:`handplan.MissingExtraError` with that command.
"""

from handplan.simulation.metrics import Simulation
from handplan.simulation.replay import simulate
from handplan.simulation.settings import MODES, SimSettings, SimulationError

__all__ = ["simulate", "Simulation", "SimSettings", "SimulationError", "MODES"]
