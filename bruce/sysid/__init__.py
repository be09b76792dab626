"""System identification of BRUCE's mass-inertial parameters (dissertation section 2.4.3, eq. 2.192).

Pipeline: :mod:`~bruce.sysid.excitation` (finite Fourier series per joint, optimized for the condition number of the
identifiable part of the regressor within joint limits) -> :mod:`~bruce.sysid.run` (execute it in MuJoCo on a robot
hung by the torso, joint PD tracking, record) -> :mod:`~bruce.sysid.fit` (least squares pulled toward the nominal
parameters with the log-det / entropic divergence of the pseudo-inertias: physically consistent and convex) ->
``bruce sysid apply`` (a reviewed ``config/robot.identified.toml``). :mod:`~bruce.sysid.perturb` makes the perturbed
"true" robot for simulation studies; :mod:`~bruce.sysid.params` holds the 10-parameter body representation.
"""
