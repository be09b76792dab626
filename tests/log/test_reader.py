"""One unreadable schema skips its channel; ``info`` and ``export`` still read the rest of the file (#19)."""

from __future__ import annotations

from bruce.log import format as fmt
from bruce.log.info import format_info, info
from bruce.log.reader import read_log
from bruce.shm.schemas import JOINTS, SENSE


def write_with_a_bad_schema(path: str) -> None:
    from mcap.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile=fmt.PROFILE, library="test")
        good = fmt.register_channels(w, "raw", "t", "sense", SENSE.dtype, SENSE.name, SENSE.version, {}, {})
        sid = w.register_schema("joints", fmt.SCHEMA_ENCODING, b'{"segment": "joints", "dtype": {broken')
        bad = w.register_channel(fmt.topic("t", "joints"), fmt.MESSAGE_ENCODING, sid, {})
        for k in range(1, 11):
            w.add_message(good, k, SENSE.zeros().tobytes(), k, 2 * k)
            w.add_message(bad, k, JOINTS.zeros().tobytes(), k, 2 * k)
        w.finish()


def test_one_bad_schema_does_not_refuse_the_whole_file(tmp_path, cli):
    path = str(tmp_path / "bad_schema.mcap")
    write_with_a_bad_schema(path)
    log = read_log(path)  # used to raise UserError for the whole file
    assert list(log.channels) == ["sense"] and len(log.channels["sense"]) == 10
    assert list(log.bad_channels) == [fmt.topic("t", "joints")]
    d = info(log)
    assert d["messages"] == 10 and fmt.topic("t", "joints") in d["bad_channels"]
    assert "skipped channel" in format_info(d)
    r = cli("log", "info", path)
    assert r.returncode == 0 and "sense" in r.stdout, r.stderr
    out = tmp_path / "csv"
    r = cli("log", "export", path, "--csv", str(out))
    assert r.returncode == 0, r.stderr
    assert (out / "sense.csv").exists() and not (out / "joints.csv").exists()
