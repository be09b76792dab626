"""Authentication and authorization of remote commands with Zenoh's own features, on real sessions over loopback.

* ``--allow-commands`` on a non-loopback endpoint without authentication: one line, exit 2.
* User/password (``transport/auth/usrpwd``): an authenticated session's command is accepted; a session without
  credentials is refused by Zenoh (no link, no command).
* Mutual TLS: the command carries the client certificate's common name as its identity; a client without a
  certificate is refused; an authenticated client that the access-control rules deny cannot command.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import time

import pytest

from bruce.bridge.session import authentication_gaps, bridge_spec, is_loopback
from bruce.errors import UserError
from bruce.shm import Segment
from bruce.shm.schemas import USER
from tests.bridge.test_bridge import bridge, free_port, ns, user_record  # noqa: F401

pytest.importorskip("zenoh")

from bruce.bridge.bridge import BridgeOptions, ZenohBridge  # noqa: E402
from bruce.bridge.commands import CommandSender  # noqa: E402
from bruce.bridge.remote import RemoteRobot  # noqa: E402
from bruce.bridge.session import SessionSpec  # noqa: E402


def write(path, doc) -> str:
    path.write_text(json.dumps(doc))  # JSON is JSON5
    return str(path)


def test_loopback_and_authentication_rules(tmp_path):
    assert is_loopback("tcp/127.0.0.1:7447") and is_loopback("tcp/[::1]:7447") and is_loopback("tls/localhost:1")
    assert not is_loopback("tcp/0.0.0.0:7447") and not is_loopback("tcp/192.168.1.20:7447")
    assert authentication_gaps(bridge_spec()) == []
    assert authentication_gaps(bridge_spec(listen=["tcp/0.0.0.0:7447"])) == ["listen tcp/0.0.0.0:7447"]
    pw = write(tmp_path / "pw.json5", {"transport": {"auth": {"usrpwd": {
        "user": "robot", "password": "x", "dictionary_file": str(tmp_path / "d.txt")}}}})
    assert authentication_gaps(bridge_spec(listen=["tcp/0.0.0.0:7447"], config_file=pw)) == []
    tls = write(tmp_path / "tls.json5", {"transport": {"link": {"tls": {"root_ca_certificate": "ca.pem",
                                                                        "enable_mtls": True}}}})
    # mutual TLS authenticates tls/ endpoints only; a plain tcp/ endpoint beside it is still open
    assert authentication_gaps(bridge_spec(listen=["tls/0.0.0.0:7447", "tcp/0.0.0.0:7448"], config_file=tls)) == [
        "listen tcp/0.0.0.0:7448"]
    # the file's own endpoints count too (merged with --listen/--connect)
    f = write(tmp_path / "ep.json5", {"listen": {"endpoints": ["tcp/0.0.0.0:7447"]}})
    assert bridge_spec(listen=["tcp/127.0.0.1:9"], config_file=f).endpoints() == (
        ["tcp/0.0.0.0:7447", "tcp/127.0.0.1:9"], [])
    with pytest.raises(UserError, match="needs authentication"):
        ZenohBridge(BridgeOptions("r", (), allow_commands=True, session=bridge_spec(listen=["tcp/0.0.0.0:7447"])))
    with pytest.raises(UserError, match="zenoh-config"):
        bridge_spec(config_file=str(tmp_path / "missing.json5")).config()
    # without --mode the file's mode counts (a bridge that is a client of the file's router)
    cl = write(tmp_path / "client.json5", {"mode": "client", "connect": {"endpoints": ["tcp/127.0.0.1:9"]}})
    assert bridge_spec(None, config_file=cl).mode == "client" and bridge_spec(None).mode == "peer"
    assert bridge_spec("peer", config_file=cl).mode == "peer"


def test_cli_refuses_unauthenticated_network_commands(cli, tmp_path):
    r = cli("bridge", "zenoh", "--robot", "r", "--segments", "state", "--listen", "tcp/0.0.0.0:7447",
            "--allow-commands", timeout=60)
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "needs authentication" in lines[0] and "Traceback" not in r.stderr
    r = cli("bridge", "zenoh", "--robot", "r", "--zenoh-config", str(tmp_path / "nope.json5"), timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


def _send(rr: RemoteRobot, ns: str, fields: dict, wait_ready: float = 10.0) -> dict:
    s = CommandSender(rr.session, ns)
    try:
        s.wait_ready(wait_ready)
        return s.send(fields, wait=5.0)
    finally:
        s.close()


def test_user_password_authenticated_session_commands_and_unauthenticated_is_refused(ns, tmp_path):
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    (tmp_path / "users.txt").write_text("robot:robot-secret\noperator:op-secret\n")
    robot_cfg = write(tmp_path / "robot.json5", {"transport": {"auth": {"usrpwd": {
        "user": "robot", "password": "robot-secret", "dictionary_file": str(tmp_path / "users.txt")}}}})
    op_cfg = write(tmp_path / "op.json5", {"transport": {"auth": {"usrpwd": {"user": "operator",
                                                                             "password": "op-secret"}}}})
    bad_cfg = write(tmp_path / "bad.json5", {"transport": {"auth": {"usrpwd": {"user": "operator",
                                                                              "password": "guess"}}}})
    spec = SessionSpec("peer", (ep,), (), config_file=robot_cfg)
    with ZenohBridge(BridgeOptions(ns, (), allow_commands=True, deadline_s=120.0, session=spec)) as b:
        with RemoteRobot(ep, ns, config_file=op_cfg) as rr:
            ack = _send(rr, ns, {"mode": "stand", "walk": 1, "vx": 0.1})
            assert ack["accepted"] and ack["identity"] == f"zid:{rr.session.info.zid()}"
        rec, seq = user_record(ns)
        assert rec["vx"] == 0.1 and seq == ack["user_seq"]
        for cfg in (None, bad_cfg):  # no credentials, wrong password: Zenoh refuses the link
            with pytest.raises(UserError, match="cannot open the Zenoh session"):
                RemoteRobot(ep, ns, config_file=cfg, timeout=2.0)
        st = b.stats()["commands"]
        assert user_record(ns)[1] == seq and st["accepted"] == 1 and st["rejected"] == 0, st
    Segment.create("user", USER, namespace=ns).close(unlink=True)


def _certs(d) -> dict[str, str]:
    """A test CA and certificates (CN robot, alice, bob) for 127.0.0.1 / localhost, made with openssl."""
    def run(*args: str) -> None:
        subprocess.run(["openssl", *args], cwd=d, check=True, capture_output=True, timeout=60)

    run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem", "-days", "2",
        "-subj", "/CN=bruce-test-ca")
    (d / "san.ext").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    for cn in ("robot", "alice", "bob"):
        run("req", "-newkey", "rsa:2048", "-nodes", "-keyout", f"{cn}.key", "-out", f"{cn}.csr", "-subj", f"/CN={cn}")
        run("x509", "-req", "-in", f"{cn}.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial", "-out",
            f"{cn}.pem", "-days", "2", "-extfile", "san.ext")
    return {cn: str(d / cn) for cn in ("ca", "robot", "alice", "bob")}


def _tls(c: dict[str, str], who: str | None) -> dict:
    t: dict = {"root_ca_certificate": c["ca"] + ".pem", "enable_mtls": True}
    if who is not None:
        t.update(listen_private_key=c[who] + ".key", listen_certificate=c[who] + ".pem",
                 connect_private_key=c[who] + ".key", connect_certificate=c[who] + ".pem")
    return {"transport": {"link": {"tls": t}}}


@pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl (to make test certificates) not installed")
def test_mutual_tls_identity_and_access_control(ns, tmp_path):
    c = _certs(tmp_path)
    port = free_port()
    ep = f"tls/127.0.0.1:{port}"
    robot = _tls(c, "robot")
    # access control on the bridge's session: bob is authenticated but may not put commands
    robot["access_control"] = {
        "enabled": True, "default_permission": "allow",
        "rules": [{"id": "no-commands", "permission": "deny", "flows": ["ingress"], "messages": ["put"],
                   "key_exprs": [f"bruce/{ns}/user"]}],
        "subjects": [{"id": "bob", "cert_common_names": ["bob"]}],
        "policies": [{"rules": ["no-commands"], "subjects": ["bob"]}]}
    spec = SessionSpec("peer", (ep,), (), config_file=write(tmp_path / "robot.json5", robot))
    remote_ep = f"tls/localhost:{port}"  # the certificate names localhost / 127.0.0.1
    # deadline far beyond the test: the only write after alice's command would be bob's
    with ZenohBridge(BridgeOptions(ns, (), allow_commands=True, deadline_s=120.0, session=spec)) as b:
        with RemoteRobot(remote_ep, ns, config_file=write(tmp_path / "alice.json5", _tls(c, "alice"))) as rr:
            ack = _send(rr, ns, {"mode": "stand", "walk": 1, "vx": 0.15})
            assert ack["accepted"] and ack["identity"] == "alice"  # the certificate's CN, not a declared name
        rec, seq = user_record(ns)
        assert rec["vx"] == 0.15
        with RemoteRobot(remote_ep, ns, config_file=write(tmp_path / "bob.json5", _tls(c, "bob"))) as rr:
            with pytest.raises(UserError, match="no answer"):  # denied by the ACL: the bridge never sees it
                _send(rr, ns, {"vx": 0.3}, wait_ready=2.0)
        with pytest.raises(UserError, match="cannot open the Zenoh session"):  # no client certificate
            RemoteRobot(remote_ep, ns, config_file=write(tmp_path / "anon.json5", _tls(c, None)), timeout=2.0)
        st = b.stats()["commands"]
        assert user_record(ns)[1] == seq and st["accepted"] == 1 and st["rejected"] == 0, st
    Segment.create("user", USER, namespace=ns).close(unlink=True)


def test_router_acl_keeps_fake_state_samples_from_remote_viewers(ns, tmp_path):
    """The router setup of docs/bridge.md with three sessions around a router (a zenoh-python session in router
    mode, user/password + access control): the bridge (client, as the robot user) publishes `state`; a rogue
    authenticated client puts well-formed fake `state` samples; the operator's subscription sees only the robot's."""
    import zenoh

    from bruce.bridge import wire
    from bruce.shm import layout as L
    from bruce.shm.schemas import STATE
    from tests.bridge.test_bridge import wait_for

    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    users = tmp_path / "users.txt"
    users.write_text("robot:robot-pw\noperator:op-pw\nrogue:rogue-pw\n")
    router_cfg = {"mode": "router", "listen": {"endpoints": [ep]}, "scouting": {"multicast": {"enabled": False}},
                  "transport": {"auth": {"usrpwd": {"user": "router", "password": "-",
                                                    "dictionary_file": str(users)}}},
                  "access_control": {
                      "enabled": True, "default_permission": "allow",
                      "rules": [{"id": "telemetry-is-the-robots", "permission": "deny", "flows": ["ingress"],
                                 "messages": ["put"], "key_exprs": [f"bruce/{ns}/state", f"bruce/{ns}/state/schema"]}],
                      "subjects": [{"id": "not-the-robot", "usernames": ["operator", "rogue"]}],
                      "policies": [{"rules": ["telemetry-is-the-robots"], "subjects": ["not-the-robot"]}]}}
    router = zenoh.open(zenoh.Config.from_json5(json.dumps(router_cfg)))

    def creds(name: str, user: str, pw: str) -> str:
        return write(tmp_path / f"{name}.json5", {"transport": {"auth": {"usrpwd": {"user": user, "password": pw}}}})

    w = Segment.create("state", STATE, namespace=ns)
    rogue = None
    try:
        w.write(STATE.record(tick=0))
        spec = SessionSpec("client", (), (ep,), config_file=creds("robot", "robot", "robot-pw"))
        with ZenohBridge(BridgeOptions(ns, ("state",), session=spec)):
            with RemoteRobot(ep, ns, config_file=creds("op", "operator", "op-pw")) as rr:
                sub = rr.subscribe("state", STATE)
                rogue = zenoh.open(zenoh.Config.from_json5(json.dumps({
                    "mode": "client", "connect": {"endpoints": [ep]}, "scouting": {"multicast": {"enabled": False}},
                    "transport": {"auth": {"usrpwd": {"user": "rogue", "password": "rogue-pw"}}}})))
                fake = STATE.record(tick=999_999, p_wb=[9.0, 9.0, 9.0])
                att = wire.pack_attachment(10**6, 0, L.dtype_hash(STATE.dtype))
                k = 0
                t_end = time.monotonic() + 30  # hang guard
                while sub.stats()["received"] < 40 and time.monotonic() < t_end:
                    k += 1
                    w.write(STATE.record(tick=k))
                    rogue.put(wire.data_key(ns, "state"), fake.tobytes(), encoding=wire.ENCODING_RECORD,
                              attachment=att)
                    time.sleep(0.01)
                wait_for(lambda: sub.stats()["received"] >= 40, 10, "the robot's samples")
                ticks = []
                while True:
                    try:
                        ticks.append(int(sub.get(timeout=0.2).record["tick"]))
                    except TimeoutError:
                        break
        assert len(ticks) >= 40 and 999_999 not in ticks and ticks == sorted(ticks)
    finally:
        if rogue is not None:
            rogue.close()
        router.close()
        w.close(unlink=True)


def test_zenoh_shared_memory_is_off_unless_a_config_file_turns_it_on(tmp_path):
    """Zenoh's SHM transport leaves 16 MB pools in /dev/shm (eclipse-zenoh/zenoh#2787); the stack's sessions do not
    open it by default. A user's config file keeps Zenoh's own settings."""
    off = json.loads(SessionSpec().config().get_json("transport/shared_memory/enabled"))
    assert off is False
    f = tmp_path / "z.json5"
    f.write_text('{transport: {shared_memory: {enabled: true}}}')
    assert json.loads(SessionSpec(config_file=str(f)).config().get_json("transport/shared_memory/enabled")) is True
