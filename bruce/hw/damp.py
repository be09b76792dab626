"""Put every BEAR of the chain into hardware damping (torque_enable = 3), whatever else is running.

Used by ``scripts/bruce-stop.sh`` after stopping the stack, so a stop always ends in damping even if the driver
died without cleaning up. Opens the port without the exclusive lock (a hung driver may still hold it); damping is
latched in the BEARs (only a write of 0 releases it), so a concurrent writer cannot undo it by streaming goals.

    python -m bruce.hw.damp [--port DEV] [--repeat N]
"""

from __future__ import annotations

import argparse
import sys
import time

from bruce.config import load_robot
from bruce.hw import bear_protocol as bp
from bruce.hw.link import LinkError, SerialLink
from bruce.hw.rig import actuator_ids
from bruce.hw.settings import load_hardware


def damp_all(port: str, baud: int, ids: tuple[int, ...], repeat: int = 5) -> None:
    link = SerialLink(port, baud, exclusive=False)
    try:
        pkt = bp.encode_bulk(ids, (), (bp.STAT["torque_enable"],), [[int(bp.TorqueEnable.DAMPING)]] * len(ids))
        single = [bp.encode_write(i, [(bp.STAT["torque_enable"], int(bp.TorqueEnable.DAMPING))]) for i in ids]
        for _ in range(max(1, repeat)):
            link.write(pkt)
            for p in single:  # also unicast, in case the bulk packet collided with another writer's traffic
                link.write(p)
            time.sleep(0.002)
    finally:
        link.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bruce.hw.damp", description=__doc__.splitlines()[0])
    ap.add_argument("--port", help="BEAR port (default: config/hardware.toml)")
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args(argv)
    s = load_hardware()
    try:
        damp_all(a.port or s.bear.port, s.bear.baud, actuator_ids(load_robot()), a.repeat)
    except (LinkError, OSError, Exception) as e:  # noqa: BLE001 - report and fail loudly
        sys.stderr.write(f"bruce.hw.damp: could not damp: {e}\n")
        return 1
    print("damping written to all BEARs")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
