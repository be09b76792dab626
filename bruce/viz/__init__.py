"""Seeing the robot: ``bruce view`` (a viser web page) and ``bruce foxglove`` (Foxglove WebSocket streaming).

Both only read the blackboard (or a recording) and never write to it. :mod:`bruce.viz.geometry` poses the
simulator's primitives (from config/robot.toml) by forward kinematics; :mod:`bruce.viz.source` reads live segments or
an MCAP recording; :mod:`bruce.viz.view` and :mod:`bruce.viz.foxglove_stream` serve them; :mod:`bruce.viz.urdf`
writes the URDF Foxglove draws. The packages (viser, foxglove-sdk) are the ``[viz]`` extra, imported lazily.
"""
