"""The Dynamixel chain emulator against the vendor library (dynamixel-sdk) itself, on a real pty: ping, read and
write, sync read and write, the error status, a dropped and a corrupted status packet, a corrupted instruction.

The library's own port gives each transaction ~34 ms; in one process with the emulator a wait can take one
interpreter switch interval (5 ms), well inside it. Nothing here is timed.
"""

from __future__ import annotations

import pytest
from dynamixel_sdk import (COMM_RX_CORRUPT, COMM_RX_TIMEOUT, COMM_SUCCESS, GroupSyncRead, GroupSyncWrite,
                           PacketHandler, PortHandler)

from bruce.hw import dynamixel_protocol as dp
from bruce.hw.dynamixel_emulator import MODEL_XM430_W210, DynamixelChainEmulator
from bruce.hw.faults import Faults

IDS = [11, 12, 13, 14, 15, 16]
A = {k: v.addr for k, v in dp.TABLE.items()}


@pytest.fixture
def bus():
    with DynamixelChainEmulator(IDS, faults=Faults(seed=4)) as emu:
        port = PortHandler(emu.port)
        assert port.openPort() and port.setBaudRate(2_000_000)
        yield emu, port, PacketHandler(2.0)
        port.closePort()
        assert emu.error is None


def test_ping_read_write(bus):
    emu, port, ph = bus
    assert ph.ping(port, 13) == (MODEL_XM430_W210, COMM_SUCCESS, 0)
    assert ph.ping(port, 20)[1] == COMM_RX_TIMEOUT
    found, res = ph.broadcastPing(port)
    assert res == COMM_SUCCESS and sorted(found) == IDS
    assert ph.read1ByteTxRx(port, 12, A["operating_mode"]) == (3, COMM_SUCCESS, 0)
    assert ph.write2ByteTxRx(port, 12, A["position_p_gain"], 640) == (COMM_SUCCESS, 0)
    assert ph.read2ByteTxRx(port, 12, A["position_p_gain"])[0] == 640
    assert ph.write1ByteTxRx(port, 12, A["torque_enable"], 1) == (COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 12, A["operating_mode"], 1) == (COMM_SUCCESS, dp.Result.ACCESS)  # EEPROM, torque on
    assert ph.write4ByteTxRx(port, 12, A["present_position"], 5)[1] == dp.Result.ACCESS  # read-only
    # past the table: an error status without data. The library's read4ByteTxRx then raises IndexError, and its
    # readTxRx returns the CRC bytes as "data": only the ERR byte may be trusted (the driver checks it)
    _, res, err = ph.readTxRx(port, 12, 660, 4)
    assert (res, err) == (COMM_SUCCESS, dp.Result.DATA_RANGE)
    # a value whose bytes contain FF FF FD: stuffed by the library, unstuffed by the emulator, and back
    assert ph.write4ByteTxRx(port, 12, A["profile_velocity"], 0x00FDFFFF) == (COMM_SUCCESS, 0)
    assert emu.servo(12).get("profile_velocity") == 0x00FDFFFF
    assert ph.read4ByteTxRx(port, 12, A["profile_velocity"])[0] == 0x00FDFFFF


def test_sync_write_and_sync_read(bus):
    emu, port, ph = bus
    w = GroupSyncWrite(port, ph, A["goal_position"], 4)
    for k, i in enumerate(IDS):
        assert w.addParam(i, list((1000 + 100 * k).to_bytes(4, "little")))
    assert w.txPacket() == COMM_SUCCESS
    r = GroupSyncRead(port, ph, A["goal_position"], 4)
    for i in IDS:
        r.addParam(i)
    assert r.txRxPacket() == COMM_SUCCESS
    assert [r.getData(i, A["goal_position"], 4) for i in IDS] == [1000 + 100 * k for k in range(6)]
    s = GroupSyncRead(port, ph, *dp.STATE_BLOCK)
    for i in IDS:
        s.addParam(i)
    assert s.txRxPacket() == COMM_SUCCESS
    assert s.getData(11, A["present_position"], 4) == 2048  # torque off: the servo did not move


def test_hardware_error_status_alert_and_reboot(bus):
    emu, port, ph = bus
    assert ph.write1ByteTxRx(port, 14, A["torque_enable"], 1) == (COMM_SUCCESS, 0)
    emu.inject_hw_error(14, dp.HwError.OVERLOAD)
    _, res, err = ph.read1ByteTxRx(port, 14, A["torque_enable"])
    assert res == COMM_SUCCESS and err == dp.ALERT  # alert bit in every status from now on
    assert ph.read1ByteTxRx(port, 14, A["torque_enable"])[0] == 0  # overload is in 'shutdown': torque off
    assert ph.read1ByteTxRx(port, 14, A["hardware_error_status"])[0] == dp.HwError.OVERLOAD
    assert ph.write1ByteTxRx(port, 14, A["torque_enable"], 1) == (COMM_SUCCESS, dp.ALERT | dp.Result.ACCESS)
    emu.set_temperature(15, 85)  # above the 80 deg C limit
    assert ph.read1ByteTxRx(port, 15, A["hardware_error_status"])[:2] == (dp.HwError.OVERHEATING, COMM_SUCCESS)
    assert ph.reboot(port, 14) == (COMM_SUCCESS, dp.ALERT)
    assert ph.read1ByteTxRx(port, 14, A["hardware_error_status"]) == (0, COMM_SUCCESS, 0)


def test_dropped_and_corrupted_packets(bus):
    emu, port, ph = bus
    emu.faults.drop = 1.0
    assert ph.ping(port, 11)[1] == COMM_RX_TIMEOUT
    emu.faults.drop = 0.0
    emu.faults.corrupt = 0.2  # bit flips in the status bytes
    res = {ph.read4ByteTxRx(port, 11, A["present_position"])[1] for _ in range(20)}
    assert COMM_RX_CORRUPT in res or COMM_RX_TIMEOUT in res
    assert emu.faults.injected["corrupt"] > 0
    emu.faults.corrupt = 0.0
    # the servo answers again: a few attempts, since the library's own ~34 ms wait can expire while the emulator
    # thread is descheduled on a loaded machine (a timeout is not what this checks)
    assert any(ph.ping(port, 11)[1] == COMM_SUCCESS for _ in range(5))
    # an instruction with a bad CRC: the servo answers "CRC error" (result code 3)
    bad = bytearray(dp.encode_read(11, A["present_position"], 4))
    bad[-2] ^= 0xFF
    port.clearPort()
    port.writePort(bytes(bad))
    port.setPacketTimeout(11)
    pkt, res = ph.rxPacket(port, False)
    assert res == COMM_SUCCESS and pkt[4] == 11 and pkt[8] == dp.Result.CRC
    port.is_using = False
    assert emu.parser.crc_errors == 1
