"""Finger gaiting (issue 17): releasing a contact, moving its finger through free space, placing it again.

The layer sits between the step and the planner (geometry -> model -> step -> gait -> planner;
``docs/gaiting.md``). Its modules: :mod:`~handplan.gait.schedule` (the settings, the hand-given releases,
the fingers' joints), :mod:`~handplan.gait.runner` (the planner's loop with releases: the step of the held
contacts, the released finger's state, the touchdown, the look-ahead), :mod:`~handplan.gait.placement`
(where a released finger goes), :mod:`~handplan.gait.transfer` (its free-space path) and
:mod:`~handplan.gait.errors`.
"""
