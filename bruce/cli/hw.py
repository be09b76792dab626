"""``bruce hw``: find, check and calibrate the robot's devices (real ports, or ``--emulated``)."""

from __future__ import annotations

import argparse
import sys

from bruce.cli.common import Parser, add_json_flag, print_json


def _common(p: argparse.ArgumentParser, port: bool = True, dxl: bool = False) -> None:
    if port:
        p.add_argument("--port", metavar="DEV", help="BEAR serial port (default: config/hardware.toml [bear] port)")
    if dxl:
        p.add_argument("--dxl-port", metavar="DEV",
                       help="Dynamixel (arms) serial port (default: config/hardware.toml [dynamixel] port)")
        p.add_argument("--no-arms", action="store_true", help="skip the arms' Dynamixel servos")
    p.add_argument("--emulated", action="store_true", help="use the emulated devices (pseudo-terminals)")
    add_json_flag(p)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("hw", help="robot hardware: scan | ping | selftest | calibrate",
                       description="Find, check and calibrate the BEAR actuators and the IMU/contact board. "
                       "Ports and settings: config/hardware.toml. --emulated runs the same driver code against "
                       "byte-exact emulators on pseudo-terminals.")
    p.set_defaults(_parser=p)
    s = p.add_subparsers(dest="hw_command", metavar="<subcommand>", parser_class=Parser)

    q = s.add_parser("scan", help="ping every BEAR and Dynamixel ID on the chains and list the ones that answer")
    _common(q, dxl=True)
    q.add_argument("--max-id", type=int, default=32, metavar="N", help="scan IDs 0..N (default 32, at most 252)")
    q.set_defaults(func=_guard(cmd_scan))

    q = s.add_parser("ping", help="ping the robot's BEARs (IDs from config/robot.toml) and arm servos: errors, "
                     "latency")
    _common(q, dxl=True)
    q.set_defaults(func=_guard(cmd_ping))

    q = s.add_parser("selftest", help="start every device, verify registers, time bus cycles, check the IMU and "
                     "the arm servos")
    _common(q, port=False, dxl=True)
    q.add_argument("--cycles", type=int, default=500, metavar="N", help="bus cycles to time (default 500)")
    q.add_argument("--no-imu", action="store_true", help="skip the IMU/contact board")
    q.add_argument("--backend", choices=("bear", "can"), help="actuator backend (default: from config)")
    q.set_defaults(func=_guard(cmd_selftest))

    q = s.add_parser("calibrate", help="homing offsets (legs in the jig) and IMU bias, with confirmations",
                     description="Measure and save BEAR homing offsets (legs in the homing jig) and/or the IMU "
                     "bias (robot flat and still). Asks before every write to flash; refuses to run without a "
                     "terminal unless --yes.")
    _common(q)
    q.add_argument("--what", choices=("bear", "imu", "both"), default="both", help="what to calibrate")
    q.add_argument("--yes", action="store_true", help="answer yes to every confirmation (no terminal needed)")
    q.set_defaults(func=_guard(cmd_calibrate))

    q = s.add_parser("emulate", help="run emulated devices (BEAR chain + IMU board on ptys, MuJoCo-backed)",
                     description="Start the BEAR chain and IMU board emulators on pseudo-terminals, backed by MuJoCo "
                     "physics (hardware-in-the-loop) unless --no-hil, and write their port names as JSON to "
                     "--ports-file; `python -m bruce.hw.process --ports-file F` then drives them. Ctrl-C stops.")
    q.add_argument("--ports-file", default="bruce-ports.json", help="JSON file for the port names")
    q.add_argument("--no-hil", action="store_true", help="simple rotors instead of MuJoCo")
    q.add_argument("--inject", action="append", default=[], metavar="KIND:RATE",
                   help="fault injection (corrupt, drop, delay, wrong_id, garbage), e.g. corrupt:0.005")
    q.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    q.add_argument("--rt-priority", type=int, metavar="P",
                   help="BEAR emulator thread SCHED_FIFO at P (1-99), answering from the last physics sample: a "
                   "real BEAR's turnaround, for vendor clients with 1-2 ms timeouts (needs root or CAP_SYS_NICE)")
    add_json_flag(q)
    q.set_defaults(func=_guard(cmd_emulate))


def _settings(args=None):
    """config/hardware.toml; with --emulated, deadlines are widened to 20 ms: the emulators run in this process,
    sharing its interpreter, so their turnaround is not real-time (the protocol and driver code are the same)."""
    from bruce.hw.settings import load_hardware

    s = load_hardware()
    if args is not None and getattr(args, "emulated", False):
        s = s.with_(bear={"timeout_margin_s": max(s.bear.timeout_margin_s, 0.02)},
                    can={"timeout_s": max(s.can.timeout_s, 0.02)})
    return s


def _dxl_settings(args):
    """config/hardware.toml [dynamixel]; with --emulated the deadline margin is widened to 50 ms: the emulated chain
    runs in this process, and the vendor library spins on the port while it waits, so the emulator thread gets the
    interpreter only at its switch interval (5 ms), several times per transaction on a loaded machine."""
    import dataclasses

    from bruce.hw.dynamixel_driver import load_dynamixel

    d = load_dynamixel()
    if args.emulated:
        d = dataclasses.replace(d, timeout_margin_s=max(d.timeout_margin_s, 0.05))
    return d


def _arms(args, fn):
    """``fn(arms)`` on the Dynamixel port (or a fresh emulated chain); ``(result, None)`` or ``(None, error)``."""
    from bruce.hw.backend import HardwareError
    from bruce.hw.selftest import open_arms

    try:
        arms, emu = open_arms(_dxl_settings(args), args.dxl_port, args.emulated)
    except HardwareError as e:
        return None, str(e)
    try:
        return fn(arms), None
    except HardwareError as e:
        return None, str(e)
    finally:
        arms.port.closePort()
        if emu:
            emu.stop()


def _guard(fn):
    """Report a device problem (HardwareError) in one line with exit code 1."""
    def run(args) -> int:
        from bruce.hw.backend import HardwareError
        from bruce.hw.link import LinkError

        try:
            return fn(args)
        except (HardwareError, LinkError) as e:
            sys.stderr.write(f"bruce hw {args.hw_command}: {e}\n")
            return 1
    run.__name__ = fn.__name__
    return run


def _bus(args, settings):
    """A BearBus on the given/configured port, or on a fresh emulator (returned so the caller can stop it)."""
    from bruce.hw.selftest import open_bus

    if args.emulated:
        from bruce.config import load_robot
        from bruce.hw.bear_emulator import BearChainEmulator
        from bruce.hw.rig import actuator_ids

        emu = BearChainEmulator(actuator_ids(load_robot()), kt=load_robot().actuators.torque_constant).start()
        return open_bus(emu.port, settings), emu
    return open_bus(args.port or settings.bear.port, settings), None


def cmd_scan(args) -> int:
    from bruce.errors import UserError
    from bruce.hw.selftest import scan

    if not 0 <= args.max_id <= 252:
        raise UserError(f"--max-id must be in 0..252, got {args.max_id}")
    settings = _settings(args)
    bus, emu = _bus(args, settings)
    try:
        out = scan(bus, range(0, args.max_id + 1))
    finally:
        bus.link.close()
        if emu:
            emu.stop()
    out["port"] = bus.link.port
    if not args.no_arms:
        from bruce.hw.selftest import dxl_scan

        out["dynamixel"], err = _arms(args, lambda a: dxl_scan(a, range(0, args.max_id + 1)))
        out["dynamixel"] = out["dynamixel"] or []
        if err:
            out["dynamixel_error"] = err
    if args.json:
        print_json(out)
    else:
        print(f"{bus.link.port}: {len(out['found'])} BEAR(s): "
              + ", ".join(f"{i} ({','.join(v['errors']) or 'ok'})" for i, v in out["found"].items()))
        if not args.no_arms:
            print(f"Dynamixel: {len(out['dynamixel'])} servo(s): "
                  + ", ".join(f"{d['id']} (model {d['model']}, {'+'.join(d['hardware_error'] or []) or 'ok'})"
                              for d in out["dynamixel"]) + (f"  [{out['dynamixel_error']}]" if err else ""))
    return 0 if out["found"] or out.get("dynamixel") else 1


def cmd_ping(args) -> int:
    from bruce.config import load_robot
    from bruce.hw.rig import actuator_ids
    from bruce.hw.selftest import ping

    settings = _settings(args)
    bus, emu = _bus(args, settings)
    try:
        out = ping(bus, actuator_ids(load_robot()))
    finally:
        bus.link.close()
        if emu:
            emu.stop()
    if not args.no_arms:
        from bruce.hw.selftest import dxl_ping

        out["dynamixel"], err = _arms(args, dxl_ping)
        if err:
            out["dynamixel"] = {"ok": False, "error": err}
        out["ok"] = out["ok"] and out["dynamixel"]["ok"]
    if args.json:
        print_json(out)
    else:
        for i, v in out["motors"].items():
            print(f"BEAR {i:>3}: {','.join(v['errors']) or 'ok'}  {v['latency_us']:.0f} us  fw {v['version']}")
        if out["missing"]:
            print(f"missing: {out['missing']}")
        d = out.get("dynamixel")
        if d and "error" in d:
            print(f"Dynamixel: {d['error']}")
        elif d:
            for i, v in d["servos"].items():
                print(f"DXL  {i:>3}: {'+'.join(v['hardware_error'] or []) or 'ok'}  {v['latency_us']:.0f} us  "
                      f"model {v['model']}")
            if d["missing"]:
                print(f"missing Dynamixel: {d['missing']}")
    return 0 if out["ok"] else 1


def cmd_selftest(args) -> int:
    from bruce.config import load_robot
    from bruce.hw.selftest import selftest

    if args.cycles < 1:
        from bruce.errors import UserError

        raise UserError("--cycles must be >= 1")
    out = selftest(load_robot(), _settings(args), args.emulated, cycles=args.cycles, with_imu=not args.no_imu,
                   backend=args.backend, arms=None if args.no_arms else _dxl_settings(args), arms_port=args.dxl_port)
    if args.json:
        print_json(out)
    else:
        bc = out.get("bus_cycle", {})
        print(f"selftest ({'emulated' if args.emulated else 'hardware'}): {'OK' if out['ok'] else 'FAILED'}")
        if bc:
            print(f"  bus cycle p50 {bc['p50_us']:.0f} us, p99 {bc['p99_us']:.0f} us over {bc['n']} cycles, "
                  f"{out['incomplete_cycles']} incomplete")
        if "imu" in out:
            print(f"  imu {out['imu'].get('rate_hz', 0):.0f} Hz")
        if "cycle" in out.get("arms", {}):
            ac = out["arms"]["cycle"]
            print(f"  arms sync read p50 {ac['p50_us']:.0f} us, p99 {ac['p99_us']:.0f} us over {ac['n']} cycles")
        for e in out["errors"]:
            print(f"  error: {e}")
    return 0 if out["ok"] else 1


def _confirm(args, question: str) -> bool:
    if args.yes:
        return True
    sys.stderr.write(f"{question} [y/N] ")
    sys.stderr.flush()
    return sys.stdin.readline().strip().lower() in ("y", "yes")


def cmd_calibrate(args) -> int:
    import numpy as np

    from bruce.config import load_robot
    from bruce.errors import UserError
    from bruce.hw import bear_protocol as bp
    from bruce.hw.rig import actuator_ids
    from bruce.hw.selftest import homing_offsets, write_offsets

    if not args.yes and not sys.stdin.isatty():
        raise UserError("calibrate writes to the actuators' flash: run it from a terminal, or pass --yes")
    settings = _settings(args)
    robot = load_robot()
    out: dict[str, object] = {}
    if args.what in ("bear", "both"):
        if not _confirm(args, "Legs in the homing jig, E-STOP released, motors will be disabled. Continue?"):
            raise UserError("calibration aborted")
        bus, emu = _bus(args, settings)
        try:
            ids = actuator_ids(robot)
            bus.bulk(ids, (), (bp.STAT["torque_enable"],),
                     [[0]] * len(ids))
            c = settings.calibration
            nominal = np.array(list(c.jig_right) + list(c.jig_left))
            h = homing_offsets(bus, ids, nominal, c.samples)
            out["bear"] = h
            if not args.json:
                for i, raw, cur, new in zip(h["ids"], h["raw"], h["current"], h["new"]):
                    print(f"BEAR {i:>2}: reads {raw:+.4f}  offset {cur:+.4f} -> {new:+.4f}")
            if _confirm(args, "Write these offsets and save them to flash?"):
                problems = write_offsets(bus, ids, h["new"])
                h["saved"] = not problems
                h["problems"] = problems
            else:
                h["saved"] = False
        finally:
            bus.link.close()
            if emu:
                emu.stop()
    if args.what in ("imu", "both"):
        from bruce.hw.imu_driver import ImuBoard
        from bruce.hw.link import SerialLink

        emu = None
        port = settings.imu.port
        if args.emulated:
            from bruce.hw.imu_emulator import ImuBoardEmulator

            emu = ImuBoardEmulator(nominal_cmd_period_s=0.05, calibration_samples=200).start()
            port = emu.port
        if not _confirm(args, "Robot flat (IMU z up) and still for ~10 s. Continue?"):
            raise UserError("calibration aborted")
        board = ImuBoard(SerialLink(port, settings.imu.baud), settings.imu)
        try:
            out["imu"] = board.calibrate(confirm=lambda old, new: _confirm(
                args, f"IMU bias acc {np.round(new['acc'], 4)} gyro {np.round(new['gyro'], 5)}: save?"))
        finally:
            board.close()
            if emu:
                emu.stop()
    ok = all(v.get("saved", False) for v in out.values() if isinstance(v, dict))
    if args.json:
        print_json({"ok": ok, **out})
    else:
        print("calibration saved" if ok else "calibration NOT saved")
    return 0 if ok else 1


def cmd_emulate(args) -> int:
    from bruce.errors import UserError
    from bruce.hw.emulate import run
    from bruce.hw.faults import Faults

    try:
        Faults.parse(args.inject)
    except ValueError as e:
        raise UserError(str(e)) from None
    if args.rt_priority is not None and not 1 <= args.rt_priority <= 99:
        raise UserError(f"--rt-priority must be in 1..99, got {args.rt_priority}")
    sys.stderr.write(f"emulated devices: ports in {args.ports_file} (Ctrl-C to stop)\n")
    out = run(args.ports_file, hil=not args.no_hil, inject=tuple(args.inject), duration=args.duration,
              rt_priority=args.rt_priority)
    if args.json:
        print_json(out)
    return 0
