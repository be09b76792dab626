"""Every bad input a newcomer met in their first hour (issue 24) is one line on stderr and exit code 2, found before
any work is done (no simulation runs before an output path is refused)."""

from __future__ import annotations

import pytest

from bruce.cli.main import main

BAD = [
    ("sim", "--plot", "/nonexistent/dir/x.png"),
    ("sim", "--cycle-plot", "/nonexistent/dir/x.png"),
    ("sim", "--record", "/nonexistent/dir/x.mcap"),
    ("sim", "--video", "/nonexistent/dir/x.mp4"),
    ("sim", "--duration", "1e308"),
    ("sim", "--duration", "nan"),
    ("sim", "--vx", "5"),
    ("sim", "--push", "0.2:1e300:0"),
    ("sim", "--push", "0.2:10:0:0.1:elbow"),
    ("sim", "--sensor-fault", "imu_stop@nan"),
    ("sim", "--sensor-fault", "imu_stop@1:-1"),
    ("sim", "--random-pushes", "3:10-1e9:0.1-0.2"),
    ("sim", "--vxx", "0.2"),
    ("sim", "--scenario", "nope"),
    ("launch", "sim", "--duration", "1e308"),
    ("teleop", "--keys", "\\x"),
    ("log", "plot", "x.mcap", "--out", "/nonexistent/dir/a.png"),
    ("gains", "plot", "--out", "/nonexistent/dir/a.png"),
    ("rom", "push", "--plot", "/nonexistent/dir/a.png"),
    ("campaign", "plot", "/tmp", "--out", "/nonexistent/dir/a.png"),
]


@pytest.mark.parametrize("argv", BAD, ids=lambda a: " ".join(a))
def test_bad_input_is_one_line_and_exit_2(argv, capsys):
    try:
        rc = main(list(argv))
    except SystemExit as e:  # argparse's errors
        rc = e.code
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert len(err.splitlines()) == 1 and "error" in err and "Traceback" not in err, err


def test_launch_robot_without_hardware_is_one_line_with_a_hint(capsys, monkeypatch, tmp_path):
    """No device nodes (here: a hardware.toml whose ports do not exist): refused before any process starts."""
    rc = main(["launch", "robot"]) if not _ports_exist() else pytest.skip("this machine has the robot's ports")
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "--emulated" in err and "bruce hw scan" in err, err


def _ports_exist() -> bool:
    import os

    from bruce.hw.settings import load_hardware

    hw = load_hardware()
    return os.path.exists(hw.bear.port) or os.path.exists(hw.imu.port)
