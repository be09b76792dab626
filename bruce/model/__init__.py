"""The BRUCE robot model, built from ``config/robot.toml``.

- :mod:`bruce.model.structure`: the kinematic tree (DH joint placements, link inertias, foot points) shared by
  every model builder.
- :mod:`bruce.model.pin_model`: the pinocchio model (free-flyer + 10 leg joints) and the dynamics terms.
- :mod:`bruce.model.mjcf`: the MuJoCo model (MJCF XML) generated from the same structure.
"""
