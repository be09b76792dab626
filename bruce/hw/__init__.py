"""Real hardware: BEAR actuators (RS-485 serial), the IMU/foot-contact board (USB-CDC), MIT-protocol CAN motors,
byte-exact emulators of each, and the hardware driver component.

Layers (each its own module):

- pure protocol codecs, no I/O: :mod:`bear_protocol`, :mod:`imu_protocol`, :mod:`mit_can`;
- transports with hard deadlines: :mod:`link` (a serial file descriptor polled against a monotonic deadline);
- device drivers: :mod:`bear_driver` (``BearBus`` transactions, ``BearBackend``), :mod:`imu_driver`,
  :mod:`can_driver` (``CanBackend``); both actuator backends satisfy :class:`bruce.hw.backend.ActuatorBackend`;
- emulators for tests and hardware-in-the-loop: :mod:`bear_emulator`, :mod:`imu_emulator`, :mod:`can_emulator`,
  all driven by a physics backend (:mod:`physics`);
- the driver component :class:`bruce.hw.driver.HardwareDriver` (devices -> ``sense``/``joints`` records,
  ``command_joints`` -> devices, stale-command and e-stop fallback to damping) and its process wrapper.

Units: actuator ("motor") space is the BEAR output side: rad, rad/s, N*m, A. Joint space is DH angles
(see :mod:`bruce`). Times are ``time.monotonic_ns()`` integers or seconds as named.
"""
