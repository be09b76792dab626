"""The BRUCE robot model, built from ``config/robot.toml``.

- :mod:`bruce.model.structure`: the kinematic tree (DH joint placements, link inertias, foot points) shared by
  every model builder.
- :mod:`bruce.model.pin_model`: the pinocchio model (free-flyer + 10 leg joints) and the dynamics terms.
- :mod:`bruce.model.mjcf`: the MuJoCo model (MJCF XML) generated from the same structure.
- :mod:`bruce.model.dynamics`: preallocated pinocchio wrapper (H, C v + G, centroidal terms, contact Jacobians).
- :mod:`bruce.model.kinematics`: closed-form leg FK, Jacobians and their derivatives (numba, eqs. 2.8-2.86).
- :mod:`bruce.model.ik`: analytic leg IK (numba, eqs. 2.87-2.113); :class:`bruce.model.ik.IKError` on failure.
- :mod:`bruce.model.limits`: joint limits incl. the knee-dependent ankle range (Table 2.3), check and clamp.
- :mod:`bruce.model.actuator`: DH joint <-> BEAR actuator maps for position, velocity, torque (eqs. 2.114-2.119).
- :mod:`bruce.model.wholebody`: floating-base foot kinematics in world (numba, eqs. 2.120-2.145).
- :mod:`bruce.model.warmup`: importing it loads every numba kernel (call before a real-time loop).
- :mod:`bruce.model.stand`, :mod:`bruce.model.check`: the standing pose and the ``bruce model check`` cross-checks.

Importing this package imports nothing heavy; numba kernels compile or load from cache at first use.
"""
