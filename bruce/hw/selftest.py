"""Device checks behind ``bruce hw scan | ping | selftest | calibrate`` (real ports or the emulators): the BEAR
chain, the IMU board and the arms' Dynamixel servos.

Each function returns plain JSON-able data; ``ok`` is False (with ``errors``) rather than raising when a device
misbehaves, so the CLI can always print a report.
"""

from __future__ import annotations

import math
import time
import numpy as np

from bruce.config import RobotConfig
from bruce.hw import bear_protocol as bp
from bruce.hw.backend import ActuatorCommand, HardwareError
from bruce.hw import dynamixel_protocol as dp
from bruce.hw.bear_driver import READ_FAST, BearBus
from bruce.hw.dynamixel_driver import DynamixelArms, DynamixelSettings
from bruce.hw.dynamixel_emulator import DynamixelChainEmulator
from bruce.hw.link import SerialLink
from bruce.hw.settings import HardwareSettings


def _pcts(ns: list[int]) -> dict[str, float]:
    if not ns:
        return {"p50_us": math.nan, "p99_us": math.nan, "n": 0}
    a = np.asarray(ns, float) / 1e3
    return {"p50_us": float(np.percentile(a, 50)), "p99_us": float(np.percentile(a, 99)), "n": int(a.size)}


def scan(bus: BearBus, ids: range) -> dict[str, object]:
    """Ping every ID in ``ids`` once; the ones that answer, with their error byte decoded."""
    found = {}
    for i in ids:
        r = bus.ping(i, attempts=2)
        if r is not None:
            found[str(i)] = {"err": r[0], "errors": bp.decode_err(r[0]).names(), "version": r[1]}
    return {"found": found, "scanned": [ids.start, ids.stop - 1]}


def ping(bus: BearBus, ids: tuple[int, ...], attempts: int = 3) -> dict[str, object]:
    out, missing, lat = {}, [], []
    for i in ids:
        r = bus.ping(i, attempts=attempts)
        if r is None:
            missing.append(i)
            continue
        lat.append(bus.last_latency_ns)
        out[str(i)] = {"err": r[0], "errors": bp.decode_err(r[0]).names(), "version": r[1],
                       "latency_us": bus.last_latency_ns / 1e3}
    return {"ok": not missing and all(v["err"] == bp.ERR_OK for v in out.values()), "motors": out,
            "missing": missing, "latency": _pcts(lat)}


def open_arms(dxl: DynamixelSettings, port: str | None, emulated: bool
              ) -> tuple[DynamixelArms, DynamixelChainEmulator | None]:
    """The arm driver on ``port`` (default: config), or on a fresh emulated chain of the configured IDs (returned
    so the caller stops it); opened. Raises HardwareError when the port cannot be opened."""
    emu = DynamixelChainEmulator(dxl.ids).start() if emulated else None
    arms = DynamixelArms(dxl, emu.port if emu else port)
    try:
        arms.open()
    except HardwareError:
        if emu:
            emu.stop()
        raise
    return arms, emu


def _hw_error(arms: DynamixelArms, ident: int) -> list[str] | None:
    r = arms.read(ident, "hardware_error_status")
    return None if r is None else dp.hw_error_names(r[0])


def dxl_scan(arms: DynamixelArms, ids: range) -> list[dict[str, object]]:
    """Ping every ID in ``ids`` once on the Dynamixel port: the servos that answer, each with its ``id``, model
    number and hardware error status."""
    found = []
    for i in ids:
        r = arms.ping(i)
        if r is not None:
            found.append({"id": i, "model": r[0], "alert": bool(r[1] & dp.ALERT),
                          "hardware_error": _hw_error(arms, i)})
    return found


def dxl_ping(arms: DynamixelArms, attempts: int = 3) -> dict[str, object]:
    """Ping the robot's arm servos: model, status byte, latency, hardware error status."""
    out, missing, lat = {}, [], []
    for i in arms.ids:
        r = arms.ping(i, attempts)
        if r is None:
            missing.append(i)
            continue
        lat.append(arms.last_latency_ns)
        out[str(i)] = {"model": r[0], "err": r[1], "latency_us": arms.last_latency_ns / 1e3,
                       "hardware_error": _hw_error(arms, i)}
    ok = not missing and all(v["err"] == 0 and v["hardware_error"] == [] for v in out.values())
    return {"ok": ok, "servos": out, "missing": missing, "latency": _pcts(lat)}


def incomplete_limit(cycles: int, emulated: bool) -> int:
    """How many incomplete cycles fail a selftest. On hardware, more than 1 %: a device or cable that drops replies.
    Against emulators (Python threads sharing the machine's cores, scheduled as the OS likes) a late reply says
    nothing about a device, only a broken protocol path does (then nearly every cycle fails): more than half."""
    return cycles // 2 if emulated else max(1, cycles // 100)


def arms_selftest(arms: DynamixelArms, cycles: int, emulated: bool = False) -> dict[str, object]:
    """Start the arm servos as the driver does (config written and read back), then ``cycles`` sync reads at
    ``rate_hz`` with the torque left off (no goals written): latency p50/p99, incomplete and late cycles, health.
    ``emulated``: the limit of incomplete cycles of :func:`incomplete_limit`."""
    rep: dict[str, object] = {}
    errors: list[str] = []
    try:
        rep["start"] = arms.start()
    except HardwareError as e:
        return {"ok": False, "errors": [str(e)], "health": arms.health()}
    lat, bad, late = [], 0, 0
    period_ns = int(1e9 / arms.s.rate_hz)  # paced as the arm loop runs ([dynamixel] rate_hz)
    t_next = time.monotonic_ns()
    for _ in range(cycles):
        t0 = time.perf_counter_ns()
        m = arms.cycle(None)
        lat.append(time.perf_counter_ns() - t0)
        bad += int(not m.fresh.all())
        t_next += period_ns
        wait = t_next - time.monotonic_ns()
        if wait > 0:
            time.sleep(wait / 1e9)
        else:
            late += 1
    rep["cycle"] = _pcts(lat)
    rep["rate_hz"], rep["late_cycles"] = arms.s.rate_hz, late
    rep["incomplete_cycles"] = bad
    rep["q"] = m.q.tolist()
    rep["health"] = arms.health()
    if bad > incomplete_limit(cycles, emulated):
        errors.append(f"arms: {bad} of {cycles} sync reads incomplete")
    if m.faulted:
        errors.append(f"arms: {m.fault_reason}")
    rep["ok"], rep["errors"] = not errors, errors
    return rep


def selftest(robot: RobotConfig, settings: HardwareSettings, emulated: bool, cycles: int = 500,
             with_imu: bool = True, backend: str | None = None, arms: DynamixelSettings | None = None,
             arms_port: str | None = None) -> dict[str, object]:
    """Start every device as the driver does (config written and read back), then ``cycles`` bus cycles at zero
    torque with the actuators left disabled (latency p50/p99, error counters), then the IMU stream, then (with
    ``arms``) the arm servos (:func:`arms_selftest`, torque left off)."""
    from bruce.hw.rig import EmulatedRig, open_devices

    report: dict[str, object] = {"emulated": emulated, "backend": backend or settings.bear.backend}
    errors: list[str] = []
    rig = None
    try:
        if emulated:
            rig = EmulatedRig(robot, settings, with_imu=with_imu, backend=backend).__enter__()
            drv = rig.driver
        else:
            drv = open_devices(robot, settings, with_imu=with_imu)
        act = drv.act
        try:
            report["actuators"] = act.start()
        except HardwareError as e:
            errors.append(str(e))
            report["ok"], report["errors"] = False, errors
            return report
        cmd = ActuatorCommand.zeros(act.n)
        lat, bad = [], 0
        for _ in range(cycles):
            t0 = time.perf_counter_ns()
            m = act.cycle(cmd)
            lat.append(time.perf_counter_ns() - t0)
            bad += int(not m.fresh.all())
        report["bus_cycle"] = _pcts(lat)
        report["incomplete_cycles"] = bad
        report["actuator_health"] = act.health()
        if bad > incomplete_limit(cycles, emulated):
            errors.append(f"{bad} of {cycles} bus cycles incomplete")
        if m.faulted or m.estop:
            errors.append(f"actuators: {m.fault_reason or 'E-STOP'}")
        if drv.imu is not None:
            try:
                report["imu"] = drv.imu.start()
                seq0, t0 = drv.imu.sample.seq, time.monotonic()
                while time.monotonic() - t0 < 0.5:
                    drv.imu.poll()
                    time.sleep(0.001)
                rate = (drv.imu.sample.seq - seq0) / (time.monotonic() - t0)
                report["imu"]["rate_hz"] = rate
                report["imu"]["sample"] = {"acc": drv.imu.sample.acc, "gyro": drv.imu.sample.gyro,
                                           "contact": drv.imu.sample.contact}
                report["imu"]["health"] = drv.imu.health()
                if drv.imu.poll().stale:
                    errors.append("imu: stale")
            except HardwareError as e:
                errors.append(str(e))
        act.disable()  # never enabled by the selftest: leave the actuators disabled
        if rig is not None:
            errors += [f"emulator: {e!r}" for e in rig.emulator_errors()]
        if arms is not None:
            report["arms"] = _arms_report(arms, arms_port, emulated, cycles)
            errors += report["arms"]["errors"]
    finally:
        if rig is not None:
            rig.close()
    report["ok"] = not errors
    report["errors"] = errors
    return report


def _arms_report(dxl: DynamixelSettings, port: str | None, emulated: bool, cycles: int) -> dict[str, object]:
    try:
        a, emu = open_arms(dxl, port, emulated)
    except HardwareError as e:
        return {"ok": False, "errors": [f"arms: {e}"]}
    try:
        rep = arms_selftest(a, min(cycles, 200), emulated)
    except HardwareError as e:
        rep = {"ok": False, "errors": [f"arms: {e}"]}
    finally:
        a.close()
        if emu:
            emu.stop()
    if emu and emu.error is not None:
        rep["errors"].append(f"arms emulator: {emu.error!r}")
        rep["ok"] = False
    return rep


def wrap_pi(x: float) -> float:
    return (x + math.pi) % (2 * math.pi) - math.pi


def homing_offsets(bus: BearBus, ids: tuple[int, ...], nominal: np.ndarray, samples: int = 10
                   ) -> dict[str, object]:
    """Measure the offsets that make each motor read ``nominal`` in the jig: new = nominal + current - raw."""
    raw = np.zeros(len(ids))
    for _ in range(samples):
        for _attempt in range(5):
            res = bus.bulk(ids, READ_FAST)
            if not res.missing:
                break
        if res.missing:
            raise HardwareError(f"BEAR IDs {res.missing} silent during calibration")
        raw += np.array([res.values[i][0] for i in ids])
        time.sleep(0.01)
    raw /= samples
    cur = []
    for i in ids:
        r = bus.read(i, [bp.CFG["homing_offset"]], attempts=3)
        if r is None:
            raise HardwareError(f"BEAR {i}: homing_offset not readable")
        cur.append(float(r[0][0]))
    new = [wrap_pi(float(n + c - p)) for n, c, p in zip(nominal, cur, raw)]
    return {"ids": list(ids), "raw": raw.tolist(), "current": cur, "new": new}


def write_offsets(bus: BearBus, ids: tuple[int, ...], offsets: list[float]) -> list[str]:
    """Write, read back (0.01 rad), then SAVE_CFG each motor (motors must be disabled). Returns problems."""
    bad = []
    for i, off in zip(ids, offsets):
        bus.write(i, [(bp.STAT["torque_enable"], 0)])
        bus.write(i, [(bp.CFG["homing_offset"], off)])
        time.sleep(0.05)
        r = bus.read(i, [bp.CFG["homing_offset"]], attempts=3)
        if r is None or abs(float(r[0][0]) - off) > 0.01:
            bad.append(f"BEAR {i}: homing_offset read back {r and r[0][0]!r}, want {off:.4f}")
            continue
        bus.save_cfg(i)
    return bad


def open_bus(port: str, settings: HardwareSettings) -> BearBus:
    b = settings.bear
    return BearBus(SerialLink(port, b.baud), b.timeout_margin_s, b.retries)

