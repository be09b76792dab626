"""bruce: an open Python runtime for the BRUCE miniature biped.

Conventions (written once, here; every module follows them)
-----------------------------------------------------------
Units
    SI everywhere: metres, kilograms, seconds, radians, newtons, newton-metres, amperes.
    Time stamps on the blackboard are integer nanoseconds of ``time.monotonic_ns()`` (or simulated time).
Frames
    ``w`` world (inertial): z up, x forward at start, gravity ``-GRAVITY z`` (:data:`GRAVITY`).
    ``b`` base (torso body frame, same as the IMU frame): x forward, y left, z up.
    ``h`` heading frame: world frame rotated by the base yaw only.
    ``f`` foot frame of dissertation eq. 2.10 (``bR_f`` of eq. 2.26).
Legs and joints
    Right leg first, then left. Per leg, in order: hip yaw, hip roll, hip pitch, knee, ankle
    (DH angles theta_1..theta_5 of dissertation Table 2.4, eq. 2.7). "Joint space" means DH angles;
    "actuator space" means BEAR motor angles (dissertation eqs. 2.114-2.119). The 16-vector of generalised
    velocities is ``[v_b (3, base frame), w_bb (3, base frame), qdot_r (5), qdot_l (5)]`` (pinocchio's
    free-flyer convention).
Foot points
    ``toe``, ``heel``, ``mid`` (midpoint of toe and heel, a6 = 0) on the sole, and ``ankle`` (ankle joint centre).
Names
    Quantity, then frames, then the point or leg: ``p_wb`` base position in world, ``R_wb`` base orientation,
    ``v_wb`` base velocity in world, ``w_bb`` base angular velocity in base frame, ``p_wt_r`` right toe in world,
    ``J_wt_r`` its 3x16 Jacobian, ``p_bf_l`` left mid-foot in base frame.
Robot parameters
    Only in ``config/robot.toml`` (loaded by :mod:`bruce.config`). No module hard-codes a robot number.
"""

__version__ = "0.1.0"

GRAVITY = 9.81
"""m/s^2: magnitude of the world's gravity (along -z of ``w``) in every model, simulator and controller."""

G0 = 9.80665
"""m/s^2: standard gravity, the unit ``g`` of sensor datasheets (accelerometer ranges, noise densities)."""
