"""DCM footstep planning with step timing (dissertation chapter 3), pure components (no I/O, clocks or shared memory).

Modules
    :mod:`~bruce.control.dcm.params`       gait parameter sets from ``config/gait.toml`` (:func:`load_gait`)
    :mod:`~bruce.control.dcm.lip`          LIP (stance) and ballistic (flight) closed forms, gait prediction 3.15-3.50
    :mod:`~bruce.control.dcm.nominal`      nominal periodic gait 3.51-3.73 (any vx, vy, T_s, T_f, d_y, d_x)
    :mod:`~bruce.control.dcm.viability`    M-step / infinite-step capturability bounds 3.74-3.92, viability kernel
    :mod:`~bruce.control.dcm.footstep_qp`  the footstep QP with timing (OSQP) and :class:`FootstepPlanner`

The runtime API (500 Hz, one call per tick)::

    from bruce.control.dcm import FootstepPlanner, load_gait
    planner = FootstepPlanner(load_gait("bruce.walk"))          # N = preview from the set (3)
    plan = planner.update(t_in_step, "r", p_stance_xy, dcm_xy, yaw, (vx, vy, yaw_rate), com_xy, comv_xy)
    plan.footholds[0], plan.T_s, plan.T_s_remaining, plan.T_f, plan.status, plan.fail_count
    planner.touchdown(p_new_stance_xy)                           # at the detected touchdown

Swing-foot references: :class:`bruce.control.swing.SwingTrajectory`. Reduced-order experiments:
:mod:`bruce.control.rom`.
"""

from bruce.control.dcm.footstep_qp import FootstepPlanner, StepPlan
from bruce.control.dcm.nominal import NominalGait, nominal_gait
from bruce.control.dcm.params import GaitParams, load_gait
from bruce.control.dcm.viability import capture_bounds, viability_kernel

__all__ = ["FootstepPlanner", "StepPlan", "NominalGait", "nominal_gait", "GaitParams", "load_gait",
           "capture_bounds", "viability_kernel"]
