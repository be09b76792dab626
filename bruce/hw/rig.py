"""Assembling the hardware stack: real ports (:func:`open_devices`) or emulated devices on pseudo-terminals / a
virtual CAN bus (:class:`EmulatedRig`), both giving the same :class:`bruce.hw.driver.HardwareDriver`."""

from __future__ import annotations

import numpy as np

from bruce.config import RobotConfig
from bruce.hw.backend import ActuatorBackend
from bruce.hw.bear_driver import BearBackend, BearBus
from bruce.hw.bear_emulator import BearChainEmulator
from bruce.hw.driver import HardwareDriver
from bruce.hw.faults import Faults
from bruce.hw.imu_driver import ImuBoard
from bruce.hw.imu_emulator import ImuBoardEmulator
from bruce.hw.joint_map import JointMap
from bruce.hw.link import SerialLink
from bruce.hw.physics import ImuSource, PhysicsBackend, RigidRotors
from bruce.hw.settings import HardwareSettings

JOINT_NAMES_SUFFIX = ("r", "l")


def actuator_ids(robot: RobotConfig) -> tuple[int, ...]:
    return tuple(robot.actuators.ids_right) + tuple(robot.actuators.ids_left)


def _names(robot: RobotConfig) -> tuple[str, ...]:
    names = getattr(robot.joints, "names", None) or ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle")
    return tuple(f"{n}_{leg}" for leg in JOINT_NAMES_SUFFIX for n in names)


def make_bear_backend(robot: RobotConfig, settings: HardwareSettings, port: str | None = None) -> BearBackend:
    b = settings.bear
    link = SerialLink(port or b.port, b.baud)
    bus = BearBus(link, b.timeout_margin_s, b.retries)
    a = robot.actuators
    return BearBackend(bus, actuator_ids(robot), a.torque_constant, a.iq_max, a.iq_clamp,
                       np.tile(a.motor_lower, 2), np.tile(a.motor_upper, 2), b, names=_names(robot))


def make_can_backend(robot: RobotConfig, settings: HardwareSettings, bus=None) -> ActuatorBackend:
    from bruce.hw.can_driver import CanBackend, open_can_bus

    c = settings.can
    return CanBackend(bus if bus is not None else open_can_bus(c), c, names=_names(robot), mode=settings.bear.mode)


def open_devices(robot: RobotConfig, settings: HardwareSettings, with_imu: bool = True) -> HardwareDriver:
    """The driver on the real ports of ``config/hardware.toml``."""
    act = make_bear_backend(robot, settings) if settings.bear.backend == "bear" else make_can_backend(robot,
                                                                                                      settings)
    imu = ImuBoard(SerialLink(settings.imu.port, settings.imu.baud), settings.imu) if with_imu else None
    return HardwareDriver(robot, settings, act, imu)


class EmulatedRig:
    """Emulated BEAR chain (or CAN motors) and IMU board, with the real driver code on top.

    ``physics`` defaults to :class:`RigidRotors` starting at the straight-leg pose (so the ramp has work to do);
    ``imu_source`` to an IMU at rest. Use as a context manager; :attr:`driver` is ready to :meth:`start`.
    """

    def __init__(self, robot: RobotConfig, settings: HardwareSettings, faults: Faults | None = None,
                 imu_faults: Faults | None = None, physics: PhysicsBackend | None = None,
                 imu_source: ImuSource | None = None, with_imu: bool = True, imu_rate_hz: float = 1000.0,
                 imu_cmd_period_s: float = 0.05, backend: str | None = None) -> None:
        self.robot = robot
        self.settings = settings
        self.backend_kind = backend or settings.bear.backend
        jm = JointMap()
        if physics is None:
            # The emulated time advances at most two bus periods per exchange: the driver's host PD (ramp/hold,
            # ramp_kp on these light rotors) is a sampled-data loop that is unstable at periods of ~10 ms, so a
            # client delayed by a loaded machine would otherwise see its rotors swing past the joint limits
            # (JOINT_LIMIT, as a real BEAR would); a late client slows the emulated time down instead.
            physics = RigidRotors(10, p0=jm.actuator_pos(np.concatenate([robot.joints.straight] * 2)), inertia=0.02,
                                  max_gap_s=2.0 / settings.driver.rate_hz)
        self.physics = physics
        self.faults = faults if faults is not None else Faults()
        self.imu_faults = imu_faults if imu_faults is not None else Faults(seed=1)
        self.with_imu = with_imu
        self._imu_kw = dict(source=imu_source, faults=self.imu_faults, rate_hz=imu_rate_hz,
                            nominal_cmd_period_s=imu_cmd_period_s)
        self.bear_emu: BearChainEmulator | None = None
        self.can_emu = None
        self.imu_emu: ImuBoardEmulator | None = None
        self.driver: HardwareDriver | None = None
        self._closers: list = []

    def __enter__(self) -> "EmulatedRig":
        try:
            self._open()
        except BaseException:
            self.close()
            raise
        return self

    def _open(self) -> None:
        r, s = self.robot, self.settings
        if self.backend_kind == "bear":
            self.bear_emu = BearChainEmulator(actuator_ids(r), self.physics, self.faults,
                                              kt=r.actuators.torque_constant).start()
            self._closers.append(self.bear_emu.stop)
            act = make_bear_backend(r, s, port=self.bear_emu.port)
        else:
            from bruce.hw.can_emulator import CanMotorEmulator, virtual_bus

            chan = f"bruce-emu-{id(self)}"
            self.can_emu = CanMotorEmulator(s.can, self.physics, self.faults, channel=chan).start()
            self._closers.append(self.can_emu.stop)
            act = make_can_backend(r, s, bus=virtual_bus(chan))
        self._closers.append(act.close)
        imu = None
        if self.with_imu:
            self.imu_emu = ImuBoardEmulator(**self._imu_kw).start()
            self._closers.append(self.imu_emu.stop)
            imu = ImuBoard(SerialLink(self.imu_emu.port, s.imu.baud), s.imu)
            self._closers.append(imu.close)
        self.driver = HardwareDriver(r, s, act, imu)

    def close(self) -> None:
        for c in reversed(self._closers):
            try:
                c()
            except Exception:  # noqa: BLE001 - best effort teardown
                pass
        self._closers.clear()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def emulator_errors(self) -> list[BaseException]:
        return [e.error for e in (self.bear_emu, self.imu_emu, self.can_emu) if e is not None and e.error]
