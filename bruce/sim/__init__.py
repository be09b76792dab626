"""The MuJoCo driver: BRUCE simulated from the model generated from config/robot.toml.

- :mod:`bruce.sim.terrain`: terrain XML (flat, random slats, seesaw).
- :mod:`bruce.sim.driver`: :class:`MujocoDriver`, a component that owns the physics, produces the ``sense`` and
  ``joints`` readings and applies joint commands the way the BEAR actuators do (torque mode, or feed-forward torque +
  joint PD at 2 kHz, with damping when the command is stale).
- :mod:`bruce.sim.scenario`: named scenarios (pushes, velocity commands, terrain).
"""
