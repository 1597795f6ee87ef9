"""Write simulations to MCAP files that Foxglove (and any MCAP reader) opens.

Messages are JSON with JSON-schema channels named after Foxglove's schemas
(``foxglove.PoseInFrame``, ``foxglove.FrameTransform``, ``foxglove.SceneUpdate`` with
``ArrowPrimitive`` / ``SpherePrimitive`` entities, ``foxglove.Log``); the field names follow
Foxglove's published schemas, so its 3D, Plot, Raw Messages and Log panels read them directly.
Scalars, vectors and free-form records (controller commands, phases) use small ``hmas.*``
schemas that the Plot panel reads by field path (e.g. ``/landing/command.thrust_n``).

Time: every call takes the simulation time ``t`` [s]; it is written as ``log_time`` and
``publish_time`` in nanoseconds, ``round((t0 + t) * 1e9)`` with the logger's ``t0`` [s]
(0 by default: the file's clock is the simulation clock).

Quaternions come in as this library's scalar-first ``[w, x, y, z]`` and are written in
Foxglove's scalar-last ``{x, y, z, w}``. The world frame is this library's ENU (z up).

Requires the ``mcap`` package (extra ``hmas[interop]``); it is imported when a logger is made.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hmas.errors import BackendUnavailableError, InvalidInputError

__all__ = [
    "McapLogger",
    "SCHEMAS",
    "arrow_orientation",
    "log_trajectory",
    "log_landing_run",
    "log_formation_run",
    "log_tilting_run",
]


# --------------------------------------------------------------------------- schemas

_TIME = {"type": "object", "title": "time",
         "properties": {"sec": {"type": "integer", "minimum": 0},
                        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}
_VEC3 = {"type": "object", "title": "foxglove.Vector3",
         "properties": {k: {"type": "number"} for k in ("x", "y", "z")}}
_QUAT = {"type": "object", "title": "foxglove.Quaternion",
         "properties": {k: {"type": "number"} for k in ("x", "y", "z", "w")}}
_POSE = {"type": "object", "title": "foxglove.Pose",
         "properties": {"position": _VEC3, "orientation": _QUAT}}
_COLOR = {"type": "object", "title": "foxglove.Color",
          "properties": {k: {"type": "number"} for k in ("r", "g", "b", "a")}}
_ARROW = {"type": "object", "title": "foxglove.ArrowPrimitive",
          "properties": {"pose": _POSE, "shaft_length": {"type": "number"},
                         "shaft_diameter": {"type": "number"}, "head_length": {"type": "number"},
                         "head_diameter": {"type": "number"}, "color": _COLOR}}
_SPHERE = {"type": "object", "title": "foxglove.SpherePrimitive",
           "properties": {"pose": _POSE, "size": _VEC3, "color": _COLOR}}
_DURATION = {"type": "object", "properties": {"sec": {"type": "integer"},
                                              "nsec": {"type": "integer"}}}
_ENTITY = {"type": "object", "title": "foxglove.SceneEntity",
           "properties": {"timestamp": _TIME, "frame_id": {"type": "string"},
                          "id": {"type": "string"}, "lifetime": _DURATION,
                          "frame_locked": {"type": "boolean"},
                          "metadata": {"type": "array", "items": {"type": "object"}},
                          "arrows": {"type": "array", "items": _ARROW},
                          "spheres": {"type": "array", "items": _SPHERE}}}

SCHEMAS: dict[str, dict] = {
    "foxglove.PoseInFrame": {
        "type": "object", "title": "foxglove.PoseInFrame",
        "properties": {"timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE}},
    "foxglove.FrameTransform": {
        "type": "object", "title": "foxglove.FrameTransform",
        "properties": {"timestamp": _TIME, "parent_frame_id": {"type": "string"},
                       "child_frame_id": {"type": "string"}, "translation": _VEC3,
                       "rotation": _QUAT}},
    "foxglove.SceneUpdate": {
        "type": "object", "title": "foxglove.SceneUpdate",
        "properties": {"deletions": {"type": "array", "items": {"type": "object"}},
                       "entities": {"type": "array", "items": _ENTITY}}},
    "foxglove.Log": {
        "type": "object", "title": "foxglove.Log",
        "properties": {"timestamp": _TIME, "level": {"type": "integer"},
                       "message": {"type": "string"}, "name": {"type": "string"},
                       "file": {"type": "string"}, "line": {"type": "integer"}}},
    "hmas.Vector3Stamped": {
        "type": "object", "title": "hmas.Vector3Stamped",
        "properties": {"timestamp": _TIME, "frame_id": {"type": "string"},
                       "x": {"type": "number"}, "y": {"type": "number"},
                       "z": {"type": "number"}}},
    "hmas.Scalar": {
        "type": "object", "title": "hmas.Scalar",
        "properties": {"timestamp": _TIME, "value": {"type": "number"}}},
    "hmas.Record": {
        "type": "object", "title": "hmas.Record",
        "description": "free-form record: a timestamp plus named numbers, arrays and strings",
        "properties": {"timestamp": _TIME}, "additionalProperties": True},
}
"""JSON schemas by name (Foxglove's field names for the ``foxglove.*`` ones)."""


# --------------------------------------------------------------------------- helpers

def _finite_vec(v, n: int, name: str) -> np.ndarray:
    """``v`` as a float array (n,); :class:`InvalidInputError` if it has another size, is not
    numeric or holds NaN/inf (JSON, MCAP's encoding here, has no NaN)."""
    try:
        a = np.asarray(v, dtype=float).reshape(-1)
    except (TypeError, ValueError) as err:
        raise InvalidInputError(f"{name} must be {n} numbers, got {v!r}") from err
    if a.shape != (n,):
        raise InvalidInputError(f"{name} must have {n} components, got shape {np.shape(v)}")
    if not np.isfinite(a).all():
        raise InvalidInputError(f"{name} must be finite, got {a.tolist()}")
    return a


def _unit_q(q) -> np.ndarray:
    """The unit quaternion ``[w, x, y, z]`` of ``q`` (4,) (identity if None)."""
    q = np.array([1.0, 0, 0, 0]) if q is None else _finite_vec(q, 4, "q")
    nq = np.linalg.norm(q)
    if not np.isfinite(nq) or nq == 0:
        raise InvalidInputError("q must be a finite non-zero quaternion [w, x, y, z]")
    return q / nq


def _stamp(ns: int) -> dict:
    return {"sec": int(ns // 1_000_000_000), "nsec": int(ns % 1_000_000_000)}


def _v3(a) -> dict:
    return {"x": float(a[0]), "y": float(a[1]), "z": float(a[2])}


def _q(q_wxyz) -> dict:
    return {"x": float(q_wxyz[1]), "y": float(q_wxyz[2]), "z": float(q_wxyz[3]),
            "w": float(q_wxyz[0])}


def _color(rgba) -> dict:
    r, g, b, a = (float(c) for c in rgba)
    return {"r": r, "g": g, "b": b, "a": a}


def arrow_orientation(direction) -> np.ndarray:
    """Quaternion ``[w, x, y, z]`` turning +x onto ``direction`` (Foxglove arrows point along +x).

    Shortest rotation; a direction along -x gives a 180-degree turn about z.
    """
    d = np.asarray(direction, dtype=float)
    n = np.linalg.norm(d)
    if not np.isfinite(n) or n == 0.0:
        raise InvalidInputError("arrow direction must be a finite non-zero vector")
    d = d / n
    c = d[0]  # cos of the angle between +x and d
    if c < -1.0 + 1e-12:
        return np.array([0.0, 0.0, 0.0, 1.0])
    axis = np.array([0.0, -d[2], d[1]])  # e_x x d
    q = np.concatenate([[1.0 + c], axis])
    return q / np.linalg.norm(q)


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    if isinstance(v, Mapping):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


# --------------------------------------------------------------------------- logger

class McapLogger:
    """Append timestamped messages to an MCAP file (JSON encoding, JSON-schema channels).

    Parameters
    ----------
    path : str or Path
        File to write (parent folders are created; an existing file is replaced).
    t0 : float
        Offset [s] added to every ``t`` before conversion to nanoseconds.
    world_frame : str
        Frame id of the world (ENU, z up) used when a call gives none.
    compression : str
        ``"zstd"`` (default), ``"lz4"`` or ``"none"``.

    Use as a context manager, or call :meth:`close`. Each topic gets one channel on its first
    message; logging the same topic with another schema raises :class:`InvalidInputError`.
    """

    def __init__(self, path, *, t0: float = 0.0, world_frame: str = "world",
                 compression: str = "zstd") -> None:
        try:
            from mcap.writer import CompressionType, Writer
        except ModuleNotFoundError as err:  # pragma: no cover - depends on the install
            raise BackendUnavailableError(
                "writing MCAP needs the 'mcap' package: pip install 'hmas[interop]'") from err
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}
        if compression not in comp:
            raise InvalidInputError(
                f"compression {compression!r} unknown; accepted: {', '.join(comp)}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.t0 = float(t0)
        self.world_frame = world_frame
        self._file = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._file, compression=comp[compression])
        self._writer.start(profile="", library="hmas")
        self._schema_ids: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._seq: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        """Messages written per topic."""
        self._closed = False

    # -- plumbing
    def _ns(self, t: float) -> int:
        t = float(t)
        if not np.isfinite(t) or t + self.t0 < 0:
            raise InvalidInputError(f"timestamp must be finite and t0 + t >= 0 [s], got t={t}")
        return int(round((self.t0 + t) * 1e9))

    def _channel(self, topic: str, schema: str) -> int:
        if self._closed:
            raise InvalidInputError(f"logger of {self.path} is closed")
        if topic in self._channels:
            cid, sch = self._channels[topic]
            if sch != schema:
                raise InvalidInputError(
                    f"topic {topic!r} was opened with schema {sch}, not {schema}")
            return cid
        if schema not in self._schema_ids:
            data = json.dumps(SCHEMAS[schema]).encode()
            self._schema_ids[schema] = self._writer.register_schema(
                name=schema, encoding="jsonschema", data=data)
        cid = self._writer.register_channel(topic=topic, message_encoding="json",
                                            schema_id=self._schema_ids[schema])
        self._channels[topic] = (cid, schema)
        self._seq[topic] = 0
        self.counts[topic] = 0
        return cid

    def _write(self, topic: str, schema: str, ns: int, msg: dict) -> None:
        cid = self._channel(topic, schema)
        data = json.dumps(msg, separators=(",", ":"), allow_nan=False).encode()
        self._writer.add_message(channel_id=cid, log_time=ns, publish_time=ns, data=data,
                                 sequence=self._seq[topic])
        self._seq[topic] += 1
        self.counts[topic] += 1

    # -- public API
    def log_pose(self, topic: str, t: float, p, q=None, *, frame_id: str | None = None,
                 child_frame_id: str | None = None) -> None:
        """A pose: position ``p`` (3,) [m], attitude ``q`` (4,) ``[w, x, y, z]`` (identity if None).

        Written as ``foxglove.PoseInFrame`` on ``topic``; if ``child_frame_id`` is given, also
        as a ``foxglove.FrameTransform`` (parent ``frame_id``) on ``/tf`` so the 3D panel shows
        the frame.
        """
        p, q = _finite_vec(p, 3, "p"), _unit_q(q)
        ns = self._ns(t)
        frame = frame_id or self.world_frame
        self._write(topic, "foxglove.PoseInFrame", ns,
                    {"timestamp": _stamp(ns), "frame_id": frame,
                     "pose": {"position": _v3(p), "orientation": _q(q)}})
        if child_frame_id is not None:
            self.log_transform(t, frame, child_frame_id, p, q)

    def log_transform(self, t: float, parent: str, child: str, p, q=None,
                      topic: str = "/tf") -> None:
        """A ``foxglove.FrameTransform`` from ``parent`` to ``child`` (``p`` [m], ``q`` wxyz)."""
        p, q = _finite_vec(p, 3, "p"), _unit_q(q)
        ns = self._ns(t)
        self._write(topic, "foxglove.FrameTransform", ns,
                    {"timestamp": _stamp(ns), "parent_frame_id": parent,
                     "child_frame_id": child, "translation": _v3(p), "rotation": _q(q)})

    def log_vector(self, topic: str, t: float, v, *, frame_id: str | None = None) -> None:
        """A 3-vector (velocity, body rates, error, ...) as ``hmas.Vector3Stamped``."""
        v = _finite_vec(v, 3, "v")
        ns = self._ns(t)
        self._write(topic, "hmas.Vector3Stamped", ns,
                    {"timestamp": _stamp(ns), "frame_id": frame_id or self.world_frame,
                     **_v3(v)})

    def log_scalar(self, topic: str, t: float, value: float) -> None:
        """One number as ``hmas.Scalar`` (``value``); NaN/inf raise :class:`InvalidInputError`."""
        value = float(value)
        if not np.isfinite(value):
            raise InvalidInputError(f"scalar on {topic!r} must be finite, got {value}")
        ns = self._ns(t)
        self._write(topic, "hmas.Scalar", ns, {"timestamp": _stamp(ns), "value": value})

    def log_record(self, topic: str, t: float, **fields) -> None:
        """A free-form record (``hmas.Record``): numbers, strings, arrays, dicts.

        Non-finite numbers are written as ``null`` (JSON has no NaN).
        """
        ns = self._ns(t)
        rec = {"timestamp": _stamp(ns)}
        for k, v in fields.items():
            rec[k] = _nan_to_none(_jsonable(v))
        self._write(topic, "hmas.Record", ns, rec)

    def log_text(self, topic: str, t: float, message: str, level: int = 2,
                 name: str = "hmas") -> None:
        """A ``foxglove.Log`` line (level 1 debug, 2 info, 3 warning, 4 error, 5 fatal)."""
        ns = self._ns(t)
        self._write(topic, "foxglove.Log", ns,
                    {"timestamp": _stamp(ns), "level": int(level), "message": str(message),
                     "name": name, "file": "", "line": 0})

    def log_bearings(self, topic: str, t: float, origins, bearings, *,
                     frame_id: str | None = None, length: float = 1.0,
                     color=(1.0, 0.6, 0.0, 1.0), ids: Sequence[str] | None = None) -> None:
        """Bearings as arrows (``foxglove.SceneUpdate`` of ``ArrowPrimitive`` entities).

        Parameters
        ----------
        origins : (3,) or (k, 3)
            Arrow tails [m] in ``frame_id`` (one origin for all, or one per bearing).
        bearings : (3,) or (k, 3)
            Directions (normalised here) in ``frame_id``; rows that are not finite or zero are
            skipped (e.g. a lost measurement).
        length : float
            Arrow length [m] (or pass non-unit bearings and ``length=1`` to draw them as is:
            the length used is ``length * |b|`` when ``length <= 0``).
        """
        B = np.atleast_2d(np.asarray(bearings, dtype=float))
        O = np.atleast_2d(np.asarray(origins, dtype=float))
        if B.shape[-1] != 3 or O.shape[-1] != 3:
            raise InvalidInputError(
                f"origins and bearings must be (3,) or (k, 3), got {O.shape} and {B.shape}")
        if O.shape[0] == 1:
            O = np.repeat(O, B.shape[0], axis=0)
        if O.shape[0] != B.shape[0]:
            raise InvalidInputError(f"{O.shape[0]} origins for {B.shape[0]} bearings")
        ns = self._ns(t)
        frame = frame_id or self.world_frame
        arrows = []
        for o, b in zip(O, B):
            nb = np.linalg.norm(b)
            if not (np.all(np.isfinite(b)) and np.all(np.isfinite(o)) and nb > 0):
                continue
            L = float(length) if length > 0 else float(nb)
            arrows.append({"pose": {"position": _v3(o), "orientation": _q(arrow_orientation(b))},
                           "shaft_length": 0.8 * L, "shaft_diameter": 0.02 * max(L, 0.5),
                           "head_length": 0.2 * L, "head_diameter": 0.05 * max(L, 0.5),
                           "color": _color(color)})
        entity = {"timestamp": _stamp(ns), "frame_id": frame,
                  "id": ids[0] if ids else topic.strip("/").replace("/", "_"),
                  "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False, "metadata": [],
                  "arrows": arrows, "spheres": []}
        self._write(topic, "foxglove.SceneUpdate", ns, {"deletions": [], "entities": [entity]})

    def log_points(self, topic: str, t: float, points, *, frame_id: str | None = None,
                   size: float = 0.1, color=(0.2, 0.5, 1.0, 1.0)) -> None:
        """Points (``(3,)`` or ``(k, 3)`` [m]) as spheres in a ``foxglove.SceneUpdate``; rows
        that are not finite are skipped (e.g. a lost estimate), as in :meth:`log_bearings`."""
        P = np.atleast_2d(np.asarray(points, dtype=float))
        if P.shape[-1] != 3:
            raise InvalidInputError(f"points must be (3,) or (k, 3), got {P.shape}")
        ns = self._ns(t)
        spheres = [{"pose": {"position": _v3(p), "orientation": _q([1.0, 0, 0, 0])},
                    "size": _v3([size] * 3), "color": _color(color)}
                   for p in P if np.all(np.isfinite(p))]
        entity = {"timestamp": _stamp(ns), "frame_id": frame_id or self.world_frame,
                  "id": topic.strip("/").replace("/", "_"), "lifetime": {"sec": 0, "nsec": 0},
                  "frame_locked": False, "metadata": [], "arrows": [], "spheres": spheres}
        self._write(topic, "foxglove.SceneUpdate", ns, {"deletions": [], "entities": [entity]})

    def close(self) -> None:
        """Write the summary and close the file (idempotent)."""
        if not self._closed:
            self._writer.finish()
            self._file.close()
            self._closed = True

    def __enter__(self) -> McapLogger:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _nan_to_none(v: Any) -> Any:
    if isinstance(v, float) and not np.isfinite(v):
        return None
    if isinstance(v, list):
        return [_nan_to_none(x) for x in v]
    if isinstance(v, dict):
        return {k: _nan_to_none(x) for k, x in v.items()}
    return v


# --------------------------------------------------------------------------- run helpers

def _arr(x, name: str, shape_tail: tuple[int, ...], T: int) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape[0] != T or a.shape[1:] != shape_tail:
        raise InvalidInputError(
            f"{name} must have shape ({T}, {', '.join(map(str, shape_tail))}), got {a.shape}")
    return a


def _times(t) -> np.ndarray:
    t = np.asarray(t, dtype=float).reshape(-1)
    if t.size == 0 or not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0):
        raise InvalidInputError("t must be a non-empty, finite, non-decreasing array [s]")
    return t


def _yaw_quat(yaw: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], axis=-1)


def log_trajectory(logger: McapLogger, prefix: str, t, p, q=None, *,
                   child_frame_id: str | None = None, stride: int = 1) -> None:
    """Log a trajectory ``p`` (T, 3) [m], attitudes ``q`` (T, 4) wxyz, on ``prefix/pose``."""
    t = _times(t)
    p = _arr(p, "p", (3,), t.size)
    q = None if q is None else _arr(q, "q", (4,), t.size)
    for k in range(0, t.size, max(1, int(stride))):
        logger.log_pose(f"{prefix}/pose", t[k], p[k], None if q is None else q[k],
                        child_frame_id=child_frame_id)


def log_landing_run(path, t, p_uav, q_uav, p_target, *, bearings_body=None, altitude=None,
                    thrust_n=None, body_rates=None, p_target_est=None, p_ref=None, phase=None,
                    stride: int = 1) -> dict[str, int]:
    """Write a landing run (arrays over ``T`` time steps) to an MCAP file.

    Parameters
    ----------
    t : (T,) [s]; p_uav : (T, 3) [m] world ENU; q_uav : (T, 4) wxyz body FLU -> world, or
    None when the attitude was not stored (the poses are then written with identity attitude);
    p_target : (T, 3) [m]; bearings_body : (T, 3) unit, body frame (NaN rows = no measurement);
    altitude : (T,) [m]; thrust_n : (T,) [N]; body_rates : (T, 3) [rad/s] body;
    p_target_est : (T, 3) estimated platform position [m] world; p_ref : (T, 3) [m];
    phase : sequence of T strings (transitions are logged as ``foxglove.Log`` lines).

    Returns the message count per topic.
    """
    t = _times(t)
    T = t.size
    p_uav = _arr(p_uav, "p_uav", (3,), T)
    q_uav = np.tile([1.0, 0, 0, 0], (T, 1)) if q_uav is None else _arr(q_uav, "q_uav", (4,), T)
    p_target = _arr(p_target, "p_target", (3,), T)
    bb = None if bearings_body is None else _arr(bearings_body, "bearings_body", (3,), T)
    alt = None if altitude is None else _arr(altitude, "altitude", (), T)
    fz = None if thrust_n is None else _arr(thrust_n, "thrust_n", (), T)
    wr = None if body_rates is None else _arr(body_rates, "body_rates", (3,), T)
    pre = None if p_target_est is None else _arr(p_target_est, "p_target_est", (3,), T)
    pr = None if p_ref is None else _arr(p_ref, "p_ref", (3,), T)
    if phase is not None and len(phase) != T:
        raise InvalidInputError(f"phase must have {T} entries, got {len(phase)}")
    last_phase = None
    with McapLogger(path) as log:
        for k in range(0, T, max(1, int(stride))):
            tk = t[k]
            log.log_pose("/uav/pose", tk, p_uav[k], q_uav[k], child_frame_id="uav")
            log.log_pose("/target/pose", tk, p_target[k], child_frame_id="target")
            if bb is not None and np.all(np.isfinite(bb[k])):
                log.log_bearings("/uav/bearing", tk, [0.0, 0.0, 0.0], bb[k], frame_id="uav",
                                 length=0.5)
            if alt is not None and np.isfinite(alt[k]):
                log.log_scalar("/uav/altitude", tk, alt[k])
            if pre is not None and np.all(np.isfinite(pre[k])):
                log.log_points("/estimate/target", tk, pre[k], size=0.15,
                               color=(1.0, 0.1, 0.1, 0.8))
            if pr is not None:
                log.log_pose("/reference/pose", tk, pr[k])
            if fz is not None or wr is not None:
                log.log_record("/command", tk,
                               thrust_n=None if fz is None else float(fz[k]),
                               body_rates=None if wr is None else wr[k])
            if phase is not None and phase[k] != last_phase:
                log.log_text("/mission", tk, f"phase: {phase[k]}")
                last_phase = phase[k]
        counts = dict(log.counts)
    return counts


def log_formation_run(path, t, positions, *, quaternions=None, yaws=None, edges=None,
                      references=None, stride: int = 1) -> dict[str, int]:
    """Write a formation run to an MCAP file.

    Parameters
    ----------
    t : (T,) [s]; positions : (T, n, 3) [m] world; quaternions : (T, n, 4) wxyz or
    yaws : (T, n) [rad]; edges : list of (i, j) (i measures j; drawn as world-frame bearing
    arrows from i towards j); references : (n, 3) or (T, n, 3) desired positions [m].
    """
    t = _times(t)
    P = np.asarray(positions, dtype=float)
    if P.ndim != 3 or P.shape[0] != t.size or P.shape[2] != 3:
        raise InvalidInputError(f"positions must be (T, n, 3) with T={t.size}, got {P.shape}")
    n = P.shape[1]
    if quaternions is not None:
        Q = _arr(quaternions, "quaternions", (n, 4), t.size)
    elif yaws is not None:
        Q = _yaw_quat(_arr(yaws, "yaws", (n,), t.size))
    else:
        Q = None
    R = None
    if references is not None:
        R = np.asarray(references, dtype=float)
        if R.shape == (n, 3):
            R = np.broadcast_to(R, (t.size, n, 3))
        elif R.shape != (t.size, n, 3):
            raise InvalidInputError(f"references must be (n, 3) or (T, n, 3), got {R.shape}")
    E = [] if edges is None else [(int(i), int(j)) for i, j in edges]
    for i, j in E:
        if not (0 <= i < n and 0 <= j < n) or i == j:
            raise InvalidInputError(f"edge ({i}, {j}) is not a pair of distinct agents in 0..{n-1}")
    with McapLogger(path) as log:
        for k in range(0, t.size, max(1, int(stride))):
            for a in range(n):
                log.log_pose(f"/agent{a}/pose", t[k], P[k, a], None if Q is None else Q[k, a],
                             child_frame_id=f"agent{a}")
            if E:
                O = np.array([P[k, i] for i, _ in E])
                D = np.array([P[k, j] - P[k, i] for i, j in E])
                log.log_bearings("/bearings", t[k], O, D, length=0.6)
            if R is not None:
                log.log_points("/references", t[k], R[k], size=0.12, color=(0.1, 0.8, 0.2, 0.6))
        counts = dict(log.counts)
    return counts


def log_tilting_run(path, t, p, q, *, p_ref=None, q_ref=None, commands=None,
                    command_names: Sequence[str] | None = None, stride: int = 1) -> dict[str, int]:
    """Write a tilting-quadrotor run: pose ``p`` (T, 3), ``q`` (T, 4), references, commands.

    ``commands`` (T, k) are logged as a record with fields ``command_names`` (default
    ``u0..u{k-1}``) on ``/command``.
    """
    t = _times(t)
    T = t.size
    p = _arr(p, "p", (3,), T)
    q = _arr(q, "q", (4,), T)
    pr = None if p_ref is None else _arr(p_ref, "p_ref", (3,), T)
    qr = None if q_ref is None else _arr(q_ref, "q_ref", (4,), T)
    U = None
    if commands is not None:
        U = np.asarray(commands, dtype=float)
        if U.ndim != 2 or U.shape[0] != T:
            raise InvalidInputError(f"commands must be (T, k) with T={T}, got {U.shape}")
        names = list(command_names) if command_names else [f"u{i}" for i in range(U.shape[1])]
        if len(names) != U.shape[1]:
            raise InvalidInputError(f"{len(names)} command names for {U.shape[1]} columns")
    with McapLogger(path) as log:
        for k in range(0, T, max(1, int(stride))):
            log.log_pose("/uav/pose", t[k], p[k], q[k], child_frame_id="uav")
            if pr is not None:
                log.log_pose("/reference/pose", t[k], pr[k], None if qr is None else qr[k],
                             child_frame_id="reference")
            if U is not None:
                log.log_record("/command", t[k], **{nm: float(U[k, i])
                                                    for i, nm in enumerate(names)})
        counts = dict(log.counts)
    return counts
