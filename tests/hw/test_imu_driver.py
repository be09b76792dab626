"""IMU/contact board driver against the pty emulator: boot text, samples, faults, staleness, calibration."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bruce.hw.backend import HardwareError
from bruce.hw.faults import Faults
from bruce.hw.imu_driver import ImuBoard
from bruce.hw.imu_emulator import ImuBoardEmulator, wait_until
from bruce.hw.link import SerialLink
from bruce.hw.settings import load_hardware
from bruce.hw.pty_device import PtyDevice

SET = replace(load_hardware().imu, check_frames=50, stale_s=0.2, start_timeout_s=5.0, keepalive_s=0.2,
              calibration_timeout_s=10.0)


def source(t_ns):
    return np.array([0.1, -0.2, 9.8]), np.array([0.01, 0.02, -0.03]), np.array([True, False, False, True])


def test_samples_after_boot_text_and_faults():
    f = Faults(seed=5, corrupt=0.003, garbage=0.02, drop=0.02)
    with ImuBoardEmulator(source, faults=f, nominal_cmd_period_s=0.05) as emu:
        b = ImuBoard(SerialLink(emu.port, 115200), SET)
        rep = b.start()
        assert rep["frames"] >= SET.check_frames
        seq = b.sample.seq
        assert wait_until(lambda: b.poll().seq > seq + 100, 10.0)
        s = b.poll()
        assert s.acc == pytest.approx([0.1, -0.2, 9.8], abs=1e-6) and s.gyro == pytest.approx([0.01, 0.02, -0.03])
        assert list(s.contact) == [True, False, False, True]
        h = b.health()
        assert h["garbage_bytes"] >= len(b"Pinging IMU ...")  # the boot text was skipped
        assert f.injected["corrupt"] > 0 and h["bad_frames"] + h["garbage_bytes"] > 0
        assert emu.error is None
        b.close()


def test_stale_is_reported_never_republished():
    f = Faults()
    with ImuBoardEmulator(source, faults=f, nominal_cmd_period_s=0.05) as emu:
        b = ImuBoard(SerialLink(emu.port, 115200), SET)
        b.start()
        f.dead = True
        # frames already in the pty when the board died may still arrive: the claim is about what follows stale
        assert wait_until(lambda: b.poll().stale, 5.0)
        seq = b.sample.seq
        for _ in range(20):          # stale stays stale, with no new sequence number without a new frame
            s = b.poll()
            assert s.stale and s.seq == seq
        f.dead = False
        assert wait_until(lambda: not b.poll().stale, 5.0)
        b.close()


def test_calibration_handshake():
    with ImuBoardEmulator(source, nominal_cmd_period_s=0.05, calibration_samples=50) as emu:
        b = ImuBoard(SerialLink(emu.port, 115200), SET)
        out = b.calibrate()
        assert out["saved"] and out["old"]["acc"] == [0.0, 0.0, 0.0]
        assert out["new"]["acc"] == pytest.approx([0.1, -0.2, 9.8 - 9.80665], abs=1e-5)
        assert emu.saved_bias is not None and emu.mode == 0
        out = b.calibrate(confirm=lambda old, new: False)
        assert not out["saved"]
        b.close()


def test_missing_board_and_legacy_firmware():
    class Legacy(PtyDevice):
        def on_bytes(self, data, t_ns):
            pass

        def on_idle(self, t_ns):
            self.send(b"\xff\xff\x33\x80" + bytes(50))

    with Legacy() as dev:
        b = ImuBoard(SerialLink(dev.port, 115200), SET)
        with pytest.raises(HardwareError, match="legacy"):
            b.start()
        b.close()
    with ImuBoardEmulator(source, faults=Faults(dead=True)) as emu:
        b = ImuBoard(SerialLink(emu.port, 115200), replace(load_hardware().imu, start_timeout_s=0.3))
        with pytest.raises(HardwareError, match="no valid frame"):
            b.start()
        b.close()


def test_out_of_range_frame_with_valid_checksum_rejected():
    from bruce.hw import imu_protocol as ip
    from bruce.hw.imu_driver import plausible

    good = ip.decode_frame(ip.encode_frame((0.0, 0.0, 9.8), (0.1, 0.0, 0.0)))
    bad = ip.decode_frame(ip.encode_frame((0.0, 0.0, 1e6), (0.0, 0.0, 0.0)))
    assert good is not None and bad is not None  # both pass the protocol checks
    assert plausible(good) and not plausible(bad)
