"""Finger gaiting (issue 17): releasing a contact, moving its finger through free space, placing it again.

The layer sits between the step and the planner (geometry -> model -> step -> gait -> planner;
``docs/gaiting.md``). Its modules: :mod:`~handplan.gait.schedule` (the settings, the hand-given releases,
the fingers' joints), :mod:`~handplan.gait.runner` (the planner's loop with releases: the step of the held
contacts), :mod:`~handplan.gait.lookahead` (when to release, and what to try when a step fails),
:mod:`~handplan.gait.released` (the released finger's state and its touchdown), :mod:`~handplan.gait.placement`
(where a released finger goes), :mod:`~handplan.gait.kinematics` (a contact rolled ahead over the known
motion, the fingertip's geometry), :mod:`~handplan.gait.transfer` (its free-space path) and
:mod:`~handplan.gait.errors`.
"""
