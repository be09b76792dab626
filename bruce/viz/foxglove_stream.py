"""``bruce foxglove``: stream the blackboard to the Foxglove app over foxglove-sdk's WebSocket server.

Topics (all read only from the blackboard; timestamps in the messages are the wall clock at reading, Unix ns, so
Foxglove's live clock lines up; each JSON record also carries the writer's own ``t_ns``):

* ``/state``, ``/plan``, ``/joints``, ``/supervisor``, ``/user``, ``/arms``: every record of the segment (its own
  rate), JSON, with a JSON Schema generated from :mod:`bruce.shm.schemas` (arrays as nested lists, text fields as
  strings). ``/arms`` carries records only when the stack has arm servos (arm bodies in the simulator, hardware).
* ``/tf`` (``foxglove.FrameTransforms``): ``world -> base`` from the state, and each URDF link in its parent from
  the DH angles in ``state.q_model`` and the arm angles of the latest ``arms`` record (the held posture
  ``[arms] hold`` without one), what robot_state_publisher would send, at ``tf_rate_hz``.
* ``/joint_states`` (``foxglove.JointStates``): the ten leg joints (URDF joint names) from ``joints``, then the six
  arm joints from the latest ``arms`` record when there is one, at ``tf_rate_hz``.
* ``/markers`` (``foxglove.SceneUpdate``): CoM, DCM, planned foothold, swing reference, foot points coloured by
  contact and the support polygon, in ``world``, at ``tf_rate_hz``.
* ``/robot_description``: the URDF generated from config (JSON ``{"data": urdf}``, std_msgs/String's shape), sent
  when a client subscribes; also the ``/robot_description`` parameter and the asset ``package://bruce/robot.urdf``.

A segment is only read while some client subscribes to a topic fed by it, by one thread per segment blocked in
``wait_newer`` (futex): with no client connected the stack's writers pay nothing.

Subprotocols: foxglove-sdk's server accepts only ``foxglove.sdk.v1`` and answers HTTP 400 to a client that offers
``foxglove.websocket.v1`` (the official ``@foxglove/ws-protocol`` client, Lichtblick, older Foxglove). Both are the
same framing and messages (``foxglove.sdk.v1`` being a superset: extra fields a v1 client ignores), so
:class:`SubprotocolRelay` listens on the public port, rewrites only the subprotocol of the HTTP upgrade (request and
answer) and then copies bytes both ways unchanged to the SDK server, which listens on loopback.
"""

from __future__ import annotations

import asyncio
import json
import math
import re
import threading
import time
from typing import Any

import numpy as np

from bruce.config import RobotConfig
from bruce.shm import Segment, ShmError
from bruce.shm.schemas import get_schema
from bruce.viz.foxglove_client import SUBPROTOCOL as SDK_SUBPROTOCOL
from bruce.viz.foxglove_client import V1_SUBPROTOCOL
from bruce.viz.geometry import N_LEG, RobotPoser, quat_wxyz, support_polygon
from bruce.viz.urdf import URDF_PATH, build_urdf

RECORD_TOPICS = ("state", "plan", "joints", "supervisor", "user", "arms")
DERIVED = {"/tf": ("state", "arms"), "/joint_states": ("joints", "arms"), "/markers": ("state", "plan")}
"""Derived topics and the segments that feed them."""


def json_schema(schema: Any) -> dict[str, Any]:
    """JSON Schema (draft 2020-12) of a segment's records as :func:`record_to_json` writes them."""
    props: dict[str, Any] = {}
    for f in schema.fields:
        kind = np.dtype(f.type).kind
        base: dict[str, Any] = ({"type": "string"} if kind == "S" else
                                {"type": "integer"} if kind in "iub" else {"type": "number"})
        if f.unit or f.doc:
            base["description"] = f"{f.doc} [{f.unit}]" if f.unit else f.doc
        node = base
        for n in reversed(f.shape):
            node = {"type": "array", "items": node, "minItems": n, "maxItems": n}
        props[f.name] = node
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": f"bruce.{schema.name}",
            "description": schema.doc, "type": "object", "properties": props}


def record_to_json(rec: Any, schema: Any) -> dict[str, Any]:
    """A record as plain JSON types (nested lists, str for text fields; NaN/inf become null)."""
    return json.loads(RecordEncoder(schema).encode(rec))


class RecordEncoder:
    """Encodes records of one schema to JSON bytes (~40-60 us for a ``state`` record here): nested lists, text
    fields as strings, non-finite floats as null (JSON has no NaN)."""

    def __init__(self, schema: Any):
        self.fields = [(f.name, np.dtype(f.type).kind == "S", bool(f.shape)) for f in schema.fields]

    def _plain(self, rec: Any) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for name, text, shaped in self.fields:
            v = rec[name]
            if text:
                out[name] = ([x.decode(errors="replace") for x in np.ravel(v)] if shaped
                             else bytes(v).decode(errors="replace"))
            else:
                out[name] = v.tolist() if shaped else v.item()
        return out

    def encode(self, rec: Any) -> bytes:
        d = self._plain(rec)
        s = json.dumps(d, separators=(",", ":"))
        if "NaN" in s or "Infinity" in s:   # rare: rebuild with nulls
            s = json.dumps(_nulls(d), separators=(",", ":"))
        return s.encode()


def _nulls(x: Any) -> Any:
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, list):
        return [_nulls(v) for v in x]
    if isinstance(x, dict):
        return {k: _nulls(v) for k, v in x.items()}
    return x


_MAX_HEADER = 16384  # bytes of an HTTP upgrade request or answer
_PROTO_HEADER = re.compile(rb"(?im)^(sec-websocket-protocol:)([^\r\n]*)\r\n")


def rewrite_request(head: bytes) -> tuple[bytes, bool]:
    """The upgrade request ``head`` for the SDK server: ``foxglove.websocket.v1`` offered without
    ``foxglove.sdk.v1`` is offered as ``foxglove.sdk.v1``. Returns ``(head, rewritten)``."""
    offered = [p.strip() for m in _PROTO_HEADER.finditer(head) for p in m.group(2).decode("latin-1").split(",")]
    if SDK_SUBPROTOCOL in offered or V1_SUBPROTOCOL not in offered:
        return head, False
    out = _PROTO_HEADER.sub(b"", head)
    i = out.index(b"\r\n") + 2  # after the request line
    return out[:i] + f"Sec-WebSocket-Protocol: {SDK_SUBPROTOCOL}\r\n".encode() + out[i:], True


def rewrite_answer(head: bytes) -> bytes:
    """The SDK server's upgrade answer for a v1 client: the accepted subprotocol named ``foxglove.websocket.v1``."""
    return _PROTO_HEADER.sub(f"Sec-WebSocket-Protocol: {V1_SUBPROTOCOL}\r\n".encode(), head)


class SubprotocolRelay:
    """A TCP relay in front of the SDK's WebSocket server that also admits ``foxglove.websocket.v1`` clients.

    Only the HTTP upgrade is read and (for a v1 client) rewritten; afterwards bytes are copied as they come, so the
    WebSocket frames are the SDK server's own. Runs an asyncio loop in a daemon thread; :meth:`stop` ends it.
    """

    def __init__(self, host: str, port: int, upstream_port: int) -> None:
        self.upstream_port = upstream_port
        self.connections = 0
        self.v1_connections = 0
        self._loop = asyncio.new_event_loop()
        self._server = self._loop.run_until_complete(asyncio.start_server(self._client, host, port))
        self.port = int(self._server.sockets[0].getsockname()[1])
        self._tasks: set[asyncio.Task] = set()
        self._thread = threading.Thread(target=self._loop.run_forever, name="fox-relay", daemon=True)
        self._thread.start()

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        if task is not None:
            self._tasks.add(task)
        up_w = None
        try:
            head = await reader.readuntil(b"\r\n\r\n")
            if len(head) > _MAX_HEADER:
                return
            head, v1 = rewrite_request(head)
            up_r, up_w = await asyncio.open_connection("127.0.0.1", self.upstream_port)
            up_w.write(head)
            answer = await up_r.readuntil(b"\r\n\r\n")
            writer.write(rewrite_answer(answer) if v1 else answer)
            self.connections += 1
            self.v1_connections += int(v1)
            await asyncio.gather(self._pipe(reader, up_w), self._pipe(up_r, writer))
        except (asyncio.IncompleteReadError, asyncio.LimitOverrunError, ConnectionError, OSError):
            pass
        finally:
            for w in (writer, up_w):
                if w is not None:
                    w.close()
            if task is not None:
                self._tasks.discard(task)

    @staticmethod
    async def _pipe(src: asyncio.StreamReader, dst: asyncio.StreamWriter) -> None:
        try:
            while True:
                data = await src.read(1 << 16)
                if not data:
                    break
                dst.write(data)
                await dst.drain()
        except (ConnectionError, OSError):
            pass
        finally:
            dst.close()

    def stop(self) -> None:
        async def close() -> None:
            self._server.close()
            for t in list(self._tasks):
                t.cancel()
            await asyncio.sleep(0)

        if self._loop.is_running():
            asyncio.run_coroutine_threadsafe(close(), self._loop).result(timeout=5)
            self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5)
        self._loop.close()


def _ts(t_ns: int) -> Any:
    from foxglove.messages import Timestamp

    return Timestamp(t_ns // 1_000_000_000, t_ns % 1_000_000_000)


class FoxgloveStreamer:
    """Owns the server, the channels and one reader thread per segment. :meth:`stop` ends everything."""

    def __init__(self, robot: RobotConfig, namespace: str, host: str = "127.0.0.1", port: int = 8765,
                 tf_rate_hz: float = 60.0, attach_timeout: float = 3600.0):
        import foxglove
        from foxglove.channels import (
            FrameTransformsChannel,
            JointStatesChannel,
            SceneUpdateChannel,
        )


        self.namespace = namespace
        self.poser = RobotPoser(robot)
        self.half_width = robot.foot.width / 2
        self.urdf = build_urdf(robot, self.poser)
        self.tf_period = 1.0 / tf_rate_hz
        self.attach_timeout = attach_timeout
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._subs: dict[str, int] = {}
        self._wanted = {seg: threading.Event() for seg in RECORD_TOPICS}
        self.counts: dict[str, int] = {seg: 0 for seg in RECORD_TOPICS}
        self.schemas = {seg: get_schema(seg) for seg in RECORD_TOPICS}
        self.encoders = {seg: RecordEncoder(self.schemas[seg]) for seg in RECORD_TOPICS}
        self.channels = {f"/{seg}": foxglove.Channel(f"/{seg}", schema=json_schema(self.schemas[seg]),
                                                     message_encoding="json") for seg in RECORD_TOPICS}
        self.tf = FrameTransformsChannel("/tf")
        self.joint_states = JointStatesChannel("/joint_states")
        self.markers = SceneUpdateChannel("/markers")
        self.description = foxglove.Channel("/robot_description", message_encoding="json", schema={
            "$schema": "https://json-schema.org/draft/2020-12/schema", "title": "std_msgs/String",
            "type": "object", "properties": {"data": {"type": "string", "description": "URDF XML"}}})
        self._last_derived: dict[str, float] = {}
        self._last_plan: Any = None
        self._last_arms: Any = None    # the latest arms record (None: no arm servos, the arms at the held posture)
        streamer = self

        class Listener(foxglove.ServerListener):
            def on_subscribe(self, client: Any, channel: Any) -> None:
                streamer._subscribed(channel.topic, +1)

            def on_unsubscribe(self, client: Any, channel: Any) -> None:
                streamer._subscribed(channel.topic, -1)

            def on_get_parameters(self, client: Any, param_names: list[str], request_id: str | None = None) -> list:
                if not param_names or "/robot_description" in param_names:
                    return [foxglove.Parameter("/robot_description", value=streamer.urdf)]
                return []

        # the SDK server on loopback (any port); the relay on the public host:port admits both subprotocols
        self.server = foxglove.start_server(
            name=f"bruce {namespace}", host="127.0.0.1", port=0, capabilities=[foxglove.Capability.Parameters],
            server_listener=Listener(), asset_handler=self._asset)
        try:
            self.relay = SubprotocolRelay(host, port, self.server.port)
        except BaseException:
            self.server.stop()
            raise
        self.port = self.relay.port
        self.threads = [threading.Thread(target=self._reader, args=(seg,), daemon=True, name=f"fox-{seg}")
                        for seg in RECORD_TOPICS]
        for th in self.threads:
            th.start()

    # ---------------------------------------------------------------- subscriptions
    def _asset(self, uri: str) -> bytes | None:
        return self.urdf.encode() if uri in (f"package://bruce/{URDF_PATH}", URDF_PATH) else None

    def _subscribed(self, topic: str, delta: int) -> None:
        with self._lock:
            self._subs[topic] = max(0, self._subs.get(topic, 0) + delta)
            for seg in RECORD_TOPICS:
                fed = {f"/{seg}"} | {t for t, segs in DERIVED.items() if seg in segs}
                if any(self._subs.get(t, 0) > 0 for t in fed):
                    self._wanted[seg].set()
                else:
                    self._wanted[seg].clear()
        if topic == "/robot_description" and delta > 0:
            self.description.log({"data": self.urdf}, log_time=time.time_ns())

    def _has(self, topic: str) -> bool:
        return self._subs.get(topic, 0) > 0

    # ---------------------------------------------------------------- readers
    def _reader(self, seg: str) -> None:
        schema = self.schemas[seg]
        while not self._stop.is_set():
            if not self._wanted[seg].wait(0.2):
                continue
            try:
                s = Segment.attach(seg, schema, namespace=self.namespace, timeout=0.5)
            except ShmError:
                continue
            try:
                self._follow(seg, s, schema)
            finally:
                s.close()
                if seg == "arms":
                    self._last_arms = None

    def _follow(self, seg: str, s: Any, schema: Any) -> None:
        seq = 0
        while not self._stop.is_set() and self._wanted[seg].is_set():
            try:
                rec, seq, _ = s.wait_newer(seq, timeout=0.2)
            except TimeoutError:
                if s.is_orphaned():
                    return       # the stack restarted: attach to the new segment
                continue
            except ShmError:
                return
            now = time.time_ns()
            if self._has(f"/{seg}"):
                self.channels[f"/{seg}"].log(self.encoders[seg].encode(rec), log_time=now)
                self.counts[seg] += 1
            if seg == "state":
                self._derived_from_state(rec, now)
            elif seg == "plan":
                self._last_plan = rec
            elif seg == "arms":
                self._last_arms = rec
            elif seg == "joints" and self._due("/joint_states") and self._has("/joint_states"):
                self._send_joint_states(rec, now)

    def _due(self, key: str) -> bool:
        t = time.monotonic()
        if t - self._last_derived.get(key, 0.0) >= self.tf_period:
            self._last_derived[key] = t
            return True
        return False

    # ---------------------------------------------------------------- derived messages
    def _derived_from_state(self, st: Any, now: int) -> None:
        if self._has("/tf") and self._due("/tf"):
            self.tf.log(self.frame_transforms(st, now, self._last_arms), log_time=now)
        if self._has("/markers") and self._due("/markers"):
            self.markers.log(self.scene_update(st, now), log_time=now)

    def link_transforms(self, st: Any, arms: Any = None) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
        """``(parent, child, p, R)``: world -> base from the state, then every link in its parent link (the arm links
        at ``arms.q`` of an ``arms`` record, at the held posture when ``arms`` is None)."""
        parents = {ln.name: ln.parent for ln in self.poser.links}
        out = [("world", "base", np.asarray(st["p_wb"], float), np.asarray(st["R_wb"], float))]
        q_arms = None if arms is None else arms["q"]
        for name, (p, R) in self.poser.local_transforms(st["q_model"][7:17], q_arms).items():
            out.append((parents[name], name, p, R))
        return out

    def frame_transforms(self, st: Any, now: int, arms: Any = None) -> Any:
        """``foxglove.FrameTransforms`` of :meth:`link_transforms`, stamped ``now`` (Unix ns)."""
        from foxglove.messages import (
            FrameTransform,
            FrameTransforms,
            Quaternion,
            Vector3,
        )

        msgs = []
        for parent, child, p, R in self.link_transforms(st, arms):
            q = quat_wxyz(R)
            msgs.append(FrameTransform(timestamp=_ts(now), parent_frame_id=parent, child_frame_id=child,
                                       translation=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                                       rotation=Quaternion(x=float(q[1]), y=float(q[2]), z=float(q[3]),
                                                           w=float(q[0]))))
        return FrameTransforms(transforms=msgs)

    def _send_joint_states(self, jr: Any, now: int) -> None:
        self.joint_states.log(self.joint_state_message(jr, now, self._last_arms), log_time=now)

    def joint_values(self, jr: Any, arms: Any = None) -> list[tuple[str, float, float, float]]:
        """``(URDF joint name, position [rad], velocity [rad/s], effort [N m])``: the ten leg joints of a ``joints``
        record, then the six arm joints of an ``arms`` record (when not None)."""
        legs = sorted((ln for ln in self.poser.links if 0 <= ln.q_index < N_LEG), key=lambda ln: ln.q_index)
        out = [(f"{ln.name}_joint", float(jr["q"][ln.q_index]), float(jr["dq"][ln.q_index]),
                float(jr["tau"][ln.q_index])) for ln in legs]
        if arms is not None:
            out += [(f"{ln.name}_joint", float(arms["q"][ln.q_index - N_LEG]), float(arms["dq"][ln.q_index - N_LEG]),
                     float(arms["tau"][ln.q_index - N_LEG])) for ln in self.poser.arm_links]
        return out

    def joint_state_message(self, jr: Any, now: int, arms: Any = None) -> Any:
        """``foxglove.JointStates`` of :meth:`joint_values`, stamped ``now`` (Unix ns)."""
        from foxglove.messages import JointState, JointStates

        joints = [JointState(name=n, position=p, velocity=v, effort=e) for n, p, v, e in self.joint_values(jr, arms)]
        return JointStates(timestamp=_ts(now), joints=joints)

    def scene_update(self, st: Any, now: int) -> Any:
        """``foxglove.SceneUpdate`` with one entity ``bruce`` in ``world``: CoM, DCM, feet, support polygon (and the
        last plan's foothold and swing reference when a plan has been seen by the plan reader)."""
        from foxglove.messages import (
            Color,
            LinePrimitive,
            LinePrimitiveLineType,
            Point3,
            Pose,
            Quaternion,
            SceneEntity,
            SceneUpdate,
            SpherePrimitive,
            Vector3,
        )

        def sphere(p: Any, d: float, rgba: tuple[float, float, float, float]) -> Any:
            return SpherePrimitive(pose=Pose(position=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                                             orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
                                   size=Vector3(x=d, y=d, z=d), color=Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]))

        com, dcm = np.asarray(st["p_wcom"]), np.asarray(st["dcm"])
        spheres = [sphere(com, 0.024, (1.0, 0.55, 0.0, 1.0)), sphere((com[0], com[1], 0.0), 0.012, (1.0, 0.55, 0.0, 1.0)),
                   sphere((dcm[0], dcm[1], 0.0), 0.02, (0.1, 0.35, 1.0, 1.0))]
        contact = np.asarray(st["contact"], bool)
        feet = np.asarray(st["p_w_foot"], float)
        for leg in range(2):
            for k in range(2):
                c = (0.1, 0.8, 0.25, 1.0) if contact[2 * leg + k] else (0.55, 0.55, 0.55, 1.0)
                spheres.append(sphere(feet[leg, k], 0.012, c))
        plan = self._last_plan
        if plan is not None:
            spheres += [sphere(plan["p_w_target"], 0.02, (0.9, 0.1, 0.1, 1.0)),
                        sphere(plan["p_w_swing_ref"], 0.014, (0.85, 0.0, 0.85, 1.0))]
        lines = []
        poly = support_polygon(feet, contact, self.half_width)
        if len(poly) >= 2:
            lines.append(LinePrimitive(type=LinePrimitiveLineType.LineLoop, thickness=3.0, scale_invariant=True,
                                       points=[Point3(x=float(x), y=float(y), z=0.002) for x, y in poly],
                                       color=Color(r=0.1, g=0.7, b=0.25, a=1.0)))
        ent = SceneEntity(timestamp=_ts(now), frame_id="world", id="bruce", spheres=spheres, lines=lines)
        return SceneUpdate(entities=[ent])

    def stop(self) -> None:
        self._stop.set()
        for th in self.threads:
            th.join(timeout=2.0)
        self.relay.stop()
        self.server.stop()
