r"""Figures of a plan, in the layout of the paper's section 6 and beyond it.

Every figure is drawn with matplotlib's object-oriented API on the Agg canvas (no display, no
``pyplot`` state) and saved in each requested format (PNG raster and SVG vector by default), all at
:data:`FIGSIZE` inches and :data:`DPI` dots per inch (PNG: :data:`FIGURE_PIXELS`).

Figures of one plan (:func:`plot_result`), file stems in brackets:

- ``object_velocity``: the object's angular velocity about the palm x-axis [rad/s] and its angular
  acceleration [rad/s^2] vs time [s] (the paper's Fig. 6);
- ``contact_force_finger_<k>``: x, y, z components of the force the fingertip applies on the object
  [N] vs time, one figure per finger (Figs. 7-9 for a min-force plan);
- ``joint_velocity_finger_<k>``: joint velocities [rad/s] vs time, one figure per finger
  (Figs. 10-18; the title names the objective and the contact modes);
- ``contact_paths``: each contact's path in the object's and in the fingertip's surface coordinates, one
  column of panels per finger (paths that coincide in coordinates stay visible);
- ``contact_modes``: timeline of the contact modes (roll, slide, pure roll; free, hatched: a released contact);
- ``slip``: tangential slip speed [m/s] and spin [rad/s] per contact;
- ``friction_ratio``: :math:`|F_t| / (\mu F_n)` per contact, :math:`F_n = -F\cdot n_o` (1 is the
  friction cone's edge);
- ``gap_drift``: signed gap [m] and the re-anchoring drift of the integrated contact coordinates [m];
- ``grip`` (only when asked for, ``kinds=["grip"]``): each contact's normal force [N] and its distance
  from the friction cone's edge [N] (:mod:`handplan.results.stability`).

Comparison figures of several plans (:func:`plot_results`, folder ``comparison``):
joint velocities of the same finger across plans, contact-force magnitudes, the cumulative joint
velocity cost :math:`\int|\dot q|^2 dt` and the share of sliding contact-steps.

Released contacts (finger gaiting: the plan's ``active`` flags, read by :func:`contact_active`): their
samples are masked, gaps in the lines rather than zeros drawn as data (forces, slip, friction ratio, gap
and drift, grip, contact paths); the modes timeline shows them as ``free`` (hatched); a finger's force and
joint-velocity figures shade its released spans, the figures of every contact mark each release (dotted)
and touchdown (dash-dot) in the contact's colour, the contact paths with triangles (up: release, down:
touchdown); sliding shares are of the held contact-steps.

Colours: one per finger (:data:`FINGER_COLOURS`, contact ``i`` is finger ``i``), the same in every
figure of one plan; within a finger's figure, components and joints differ by line style and shade. In
comparison figures, one per plan (:data:`CASE_COLOURS`, a qualitative palette), with a line style and
marker per plan as a second cue; the sliding-share bars keep the fingers' colours.

Modules: :mod:`~handplan.plots.common` (colours, styles, sizes, axes helpers, saving),
:mod:`~handplan.plots.plan` (the figures of one plan) and :mod:`~handplan.plots.compare` (the
comparison figures); every public name is importable from :mod:`handplan.plots`.
"""

from __future__ import annotations

from handplan.palette import MODE_COLOURS
from handplan.plots.common import (
                                   CASE_COLOURS,
                                   CASE_MARKERS,
                                   CASE_STYLES,
                                   COMPONENT_STYLES,
                                   DPI,
                                   DRIFT_FLOOR,
                                   FIGSIZE,
                                   FIGURE_PIXELS,
                                   FINGER_COLOUR_NAMES,
                                   FINGER_COLOURS,
                                   FREE_MODE,
                                   JOINT_STYLES,
                                   SUPPORTED_FORMATS,
                                   PlotError,
                                   active_sliding_share,
                                   case_label,
                                   contact_active,
                                   finger_colour,
                                   finger_slug,
                                   gait_count,
                                   gait_events,
                                   load,
                                   objective_name,
                                   released_spans,
                                   save_figure,
                                   state_active,
)
from handplan.plots.compare import (
                                   case_colour,
                                   fig_compare_force_norm,
                                   fig_compare_joint_velocities,
                                   fig_compare_joint_velocity_cost,
                                   fig_compare_sliding,
                                   joint_velocity_cost,
                                   plot_comparison,
                                   plot_results,
)
from handplan.plots.plan import (
                                   FIGURE_KINDS,
                                   OPTIONAL_KINDS,
                                   fig_contact_forces,
                                   fig_contact_modes,
                                   fig_contact_paths,
                                   fig_friction_ratio,
                                   fig_gap_drift,
                                   fig_grip,
                                   fig_joint_velocities,
                                   fig_object_velocity,
                                   fig_slip,
                                   figures,
                                   friction_ratio,
                                   plot_result,
                                   tangential_slip,
)

__all__ = [
    "FINGER_COLOURS", "FINGER_COLOUR_NAMES", "MODE_COLOURS", "FIGSIZE", "DPI", "FIGURE_PIXELS", "SUPPORTED_FORMATS",
    "PlotError",
    "plot_result", "plot_results", "plot_comparison", "figures", "FIGURE_KINDS", "save_figure", "load", "case_label",
    "objective_name",
    "finger_colour", "case_colour", "CASE_COLOURS", "tangential_slip", "friction_ratio", "joint_velocity_cost",
    "fig_object_velocity", "fig_contact_forces", "fig_joint_velocities", "fig_contact_paths", "fig_contact_modes",
    "fig_slip", "fig_friction_ratio", "fig_gap_drift", "fig_compare_joint_velocities", "fig_compare_force_norm",
    "fig_compare_joint_velocity_cost", "fig_compare_sliding",
    # also public: the styles and the other kinds of figure
    "CASE_MARKERS", "CASE_STYLES", "COMPONENT_STYLES", "DRIFT_FLOOR", "JOINT_STYLES", "finger_slug", "OPTIONAL_KINDS",
    "fig_grip",
    # released contacts (finger gaiting)
    "FREE_MODE", "contact_active", "state_active", "gait_events", "gait_count", "released_spans",
    "active_sliding_share",
]
