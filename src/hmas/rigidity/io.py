"""Framework description files (JSON or TOML) -> :class:`GeneralizedFramework`.

Schema (TOML shown; JSON has the same keys)::

    name = "triangle in R3xS3"        # optional
    [[agents]]
    name = "uav0"                     # optional
    kind = "uav"                      # a kind or domain name, or give S_p / S_o instead
    position = [0.0, 0.0, 1.0]        # (3,) or (2,) for planar agents [m]
    quaternion = [1.0, 0.0, 0.0, 0.0] # optional, [w, x, y, z]; or yaw = 0.3 [rad]
    # S_p = [[1,0],[0,1],[0,0]]       # 3 x c_p, for custom agents
    # S_o = [[0],[0],[1]]             # 3 x c_o
    ...
    edges = [[0, 1], [1, 2]]          # directed: i measures j
    # undirected_edges = [[0, 1]]     # shorthand for both directions

Agents are referenced in ``edges`` by index (0-based) or by name.

Heterogeneous sensing (:mod:`hmas.rigidity.mixed`): an edge measures a bearing unless it says
otherwise. An edge may be a table with the kinds it measures,
``{from = 0, to = 1, measures = ["bearing", "distance"]}`` (kinds: ``"bearing"``,
``"distance"``, ``"heading"``; ``measures`` defaults to ``["bearing"]``), and three extra
lists are accepted::

    distance_edges = [[0, 1]]         # i measures its distance to j
    angle_edges = [[0, 1, 2]]         # i measures the angle between j and k
    heading_edges = [[0, 1]]          # i measures the relative heading of j (yaw of R_i^T R_j)

A heading needs both agents to have an orientation (a rotational dof: ``ugv``, ``uav_4dof``,
``uav`` or a custom ``S_o``); on a point agent it is refused.

A file without these keys means exactly what it meant before (bearings only).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.geometry.quaternion import quat_from_axis_angle
from hmas.rigidity.framework import (
    AGENT_KINDS,
    DOMAIN_KINDS,
    GeneralizedFramework,
    actuation_of,
)
from hmas.rigidity.graph import MixedSensing, SensingGraph

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "bundled_frameworks",
    "command_dofs_of",
    "framework_from_dict",
    "load_framework",
    "read_structured_file",
    "resolve_framework_path",
]

_TOP_KEYS = {"name", "description", "agents", "edges", "undirected_edges", "distance_edges",
             "angle_edges", "heading_edges"}
_EDGE_KEYS = {"from", "to", "measures"}
_EDGE_MEASURES = ("bearing", "distance", "heading")
_AGENT_KEYS = {"name", "kind", "position", "quaternion", "yaw", "S_p", "S_o"}


def read_structured_file(path: str | Path) -> dict:
    """Read a ``.json`` or ``.toml`` file into a dict, with clear errors."""
    path = Path(path)
    if path.is_dir():
        raise InvalidConfigError(f"{path} is a directory; give a .json or .toml file")
    if not path.exists():
        raise InvalidConfigError(f"file not found: {path}")
    if not path.is_file():  # a device, a FIFO, a socket
        raise InvalidConfigError(f"{path} is not a regular file; give a .json or .toml file")
    suffix = path.suffix.lower()
    if suffix not in (".json", ".toml"):
        raise InvalidConfigError(
            f"unsupported file type {suffix!r} for {path}; accepted: .json, .toml"
        )
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise InvalidConfigError(f"{path} is not UTF-8 text: {err}") from err
    except OSError as err:
        raise InvalidConfigError(f"cannot read {path}: {err.strerror or err}") from err
    try:
        data = json.loads(text) if suffix == ".json" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as err:
        # one line: decoder messages may quote the offending text
        msg = " ".join(str(err).split())
        raise InvalidConfigError(f"malformed {suffix[1:].upper()} in {path}: {msg}") from err
    except RecursionError as err:
        raise InvalidConfigError(f"malformed {suffix[1:].upper()} in {path}: nested too deeply"
                                 ) from err
    if not isinstance(data, Mapping):
        raise InvalidConfigError(f"{path}: the top level must be an object/table")
    return dict(data)


def _vec(value, n: tuple[int, ...], where: str) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise InvalidConfigError(f"{where} must be a list of numbers, got {value!r}") from err
    if a.shape not in n:
        raise InvalidConfigError(f"{where} must have length {' or '.join(map(str, n))}, "
                                 f"got shape {a.shape}")
    return a


def command_dofs_of(data: Mapping) -> tuple[int, int] | None:
    """``(agents, command dofs)`` of a parsed description, counted cheaply (no validation),
    or None when the description is malformed (:func:`framework_from_dict` then says how).

    Lets ``hmas rigidity`` refuse a framework too large to analyse before building it.
    """
    agents = data.get("agents") if isinstance(data, Mapping) else None
    if not isinstance(agents, list):
        return None
    c = 0
    for a in agents:
        if not isinstance(a, Mapping):
            return None
        if "S_p" in a:
            try:
                c += sum(int(np.shape(a[key])[1]) if np.ndim(a[key]) == 2 else 0
                         for key in ("S_p", "S_o") if key in a)
            except (TypeError, ValueError, IndexError):
                return None
            continue
        kind = a.get("kind", "uav")
        act = AGENT_KINDS.get(DOMAIN_KINDS.get(kind, kind)) if isinstance(kind, str) else None
        if act is None:
            return None
        c += act.c_p + act.c_o
    return len(agents), c


def framework_from_dict(data: Mapping) -> GeneralizedFramework:
    """Build a framework from a parsed description (see module docstring)."""
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise InvalidConfigError(
            f"unknown top-level key(s) {sorted(unknown)}; accepted: {sorted(_TOP_KEYS)}"
        )
    agents = data.get("agents")
    if not isinstance(agents, list) or len(agents) < 2:
        raise InvalidConfigError("'agents' must be a list of at least 2 agent tables")
    names, pos, quats, acts = [], [], [], []
    for k, a in enumerate(agents):
        where = f"agents[{k}]"
        if not isinstance(a, Mapping):
            raise InvalidConfigError(f"{where} must be a table/object")
        bad = set(a) - _AGENT_KEYS
        if bad:
            raise InvalidConfigError(f"{where}: unknown key(s) {sorted(bad)}; accepted: "
                                     f"{sorted(_AGENT_KEYS)}")
        if "position" not in a:
            raise InvalidConfigError(f"{where}: missing 'position'")
        p = _vec(a["position"], ((2,), (3,)), f"{where}.position")
        pos.append(np.r_[p, 0.0] if p.size == 2 else p)
        if "quaternion" in a and "yaw" in a:
            raise InvalidConfigError(f"{where}: give 'quaternion' or 'yaw', not both")
        if "quaternion" in a:
            q = _vec(a["quaternion"], ((4,),), f"{where}.quaternion")
            if abs(np.linalg.norm(q) - 1.0) > 1e-6:
                raise InvalidConfigError(
                    f"{where}.quaternion has norm {np.linalg.norm(q):.6g}; a unit quaternion "
                    "[w, x, y, z] is required"
                )
        else:
            yaw = a.get("yaw", 0.0)
            if isinstance(yaw, bool) or not isinstance(yaw, (int, float)) or not np.isfinite(
                    yaw):
                raise InvalidConfigError(f"{where}.yaw must be a finite number [rad], "
                                         f"got {yaw!r}")
            q = float(yaw)  # converted below, all agents at once (10^5 agents: 36 s -> 0.1 s)
        quats.append(q)
        if "kind" in a and ("S_p" in a or "S_o" in a):
            extra = "S_p" if "S_p" in a else "S_o"
            raise InvalidConfigError(
                f"{where}: '{extra}' given beside 'kind'; give 'kind' or 'S_p' (with optional "
                "'S_o'), not both")
        if "S_o" in a and "S_p" not in a:
            raise InvalidConfigError(
                f"{where}: 'S_o' given without 'S_p'; a custom agent needs 'S_p' (3 x c_p) and "
                "optionally 'S_o' (3 x c_o)")
        if "S_p" in a:
            spec = {"S_p": a["S_p"], "S_o": a.get("S_o", [])}
        else:
            spec = a.get("kind", "uav")
        try:
            acts.append(actuation_of(spec))
        except InvalidInputError as err:
            raise InvalidConfigError(f"{where}: {err}") from err
        except InvalidConfigError as err:
            raise InvalidConfigError(f"{where}: {err}") from err
        if p.size == 2 and np.any(np.abs(acts[-1].S_p[2]) > 0):
            # z = 0 would be a silent guess for an agent that moves vertically
            raise InvalidConfigError(
                f"{where}.position has 2 coordinates but the agent "
                f"({acts[-1].kind}) moves along z; give [x, y, z] (2 coordinates are accepted "
                "for planar agents only: ugv, point2, R2, SE2, R2xS1)")
        names.append(str(a.get("name", f"agent{k}")))
    if len(set(names)) != len(names):
        raise InvalidConfigError("agent names must be unique")
    index = {nm: k for k, nm in enumerate(names)}

    def resolve(v, where):
        if isinstance(v, str):
            if v not in index:
                raise InvalidConfigError(f"{where}: unknown agent name {v!r}")
            return index[v]
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise InvalidConfigError(f"{where}: agent reference must be an index or a name")
        if not 0 <= v < len(names):
            raise InvalidConfigError(f"{where}: agent index {v} out of range 0..{len(names)-1}")
        return int(v)

    edges, dist, head = [], [], []
    for key, both in (("edges", False), ("undirected_edges", True)):
        lst = data.get(key, [])
        if not isinstance(lst, list):
            raise InvalidConfigError(f"'{key}' must be a list of [i, j] pairs")
        for k, e in enumerate(lst):
            measures: list = ["bearing"]
            if isinstance(e, Mapping):
                bad = sorted(set(map(str, e)) - _EDGE_KEYS)
                if bad or "from" not in e or "to" not in e:
                    raise InvalidConfigError(
                        f"{key}[{k}]: an edge table needs 'from' and 'to' and accepts "
                        f"{sorted(_EDGE_KEYS)}" + (f"; unknown key(s) {bad}" if bad else ""))
                measures = e.get("measures", ["bearing"])
                if (not isinstance(measures, list) or not measures
                        or not all(isinstance(x, str) for x in measures)):
                    raise InvalidConfigError(
                        f"{key}[{k}].measures must be a non-empty list of measurement kinds "
                        f"{list(_EDGE_MEASURES)}, got {measures!r}")
                for x in measures:
                    if x not in _EDGE_MEASURES:
                        hint = (" (an angle needs three agents: list it in angle_edges = "
                                "[[i, j, k]])" if x == "angle" else "")
                        raise InvalidConfigError(
                            f"{key}[{k}]: unknown measurement kind {x!r}{hint}; accepted on "
                            f"an edge: {list(_EDGE_MEASURES)}")
                if len(set(measures)) != len(measures):
                    raise InvalidConfigError(f"{key}[{k}].measures lists a kind twice")
                e = [e["from"], e["to"]]
            if not isinstance(e, (list, tuple)) or len(e) != 2:
                raise InvalidConfigError(f"{key}[{k}] must be a pair [i, j] or a table "
                                         f"{{from, to, measures}}, got {e!r}")
            i, j = resolve(e[0], f"{key}[{k}]"), resolve(e[1], f"{key}[{k}]")
            pairs = [(i, j), (j, i)] if both else [(i, j)]
            if "bearing" in measures:
                edges += pairs
            if "distance" in measures:
                dist += pairs
            if "heading" in measures:
                head += pairs
    for key, out in (("distance_edges", dist), ("heading_edges", head)):
        lst = data.get(key, [])
        if not isinstance(lst, list):
            raise InvalidConfigError(f"'{key}' must be a list of [i, j] pairs")
        for k, e in enumerate(lst):
            if not isinstance(e, (list, tuple)) or len(e) != 2:
                raise InvalidConfigError(f"{key}[{k}] must be a pair [i, j], got {e!r}")
            out.append((resolve(e[0], f"{key}[{k}]"), resolve(e[1], f"{key}[{k}]")))
    ang = []
    lst = data.get("angle_edges", [])
    if not isinstance(lst, list):
        raise InvalidConfigError("'angle_edges' must be a list of [i, j, k] triples")
    for k, e in enumerate(lst):
        if not isinstance(e, (list, tuple)) or len(e) != 3:
            raise InvalidConfigError(
                f"angle_edges[{k}] must be a triple [i, j, k] (the angle at agent i between "
                f"agents j and k), got {e!r}")
        ang.append(tuple(resolve(v, f"angle_edges[{k}]") for v in e))
    if not edges and not dist and not ang and not head:
        raise InvalidConfigError("the framework has no edges; give 'edges' or "
                                 "'undirected_edges' (or 'distance_edges' / 'angle_edges' / "
                                 "'heading_edges')")
    yaws = [k for k, q in enumerate(quats) if isinstance(q, float)]
    if yaws:
        qz = quat_from_axis_angle(np.tile([0.0, 0.0, 1.0], (len(yaws), 1)),
                                  np.array([quats[k] for k in yaws]))
        for row, k in enumerate(yaws):
            quats[k] = qz[row]
    try:
        graph = SensingGraph.from_edges(len(names), edges)
        sensing = None
        if dist or ang or head:
            sensing = MixedSensing(len(names), np.array(dist, dtype=np.int64).reshape(-1, 2),
                                   np.array(ang, dtype=np.int64).reshape(-1, 3),
                                   np.array(head, dtype=np.int64).reshape(-1, 2))
        return GeneralizedFramework(graph, np.array(pos), np.array(quats), tuple(acts),
                                    tuple(names), sensing)
    except InvalidInputError as err:
        raise InvalidConfigError(str(err)) from err


def bundled_frameworks() -> dict[str, Path]:
    """Example framework files shipped with hmas (name -> path)."""
    folder = Path(__file__).resolve().parent.parent / "data" / "frameworks"
    return {f.stem: f for f in sorted(folder.glob("*.toml")) + sorted(folder.glob("*.json"))}


def resolve_framework_path(path: str | Path) -> Path:
    """``path`` itself if it exists, else a bundled example of that name (``fig2_2d``)."""
    p = Path(path)
    if p.is_file():
        return p
    bundled = bundled_frameworks()
    if str(path) in bundled:
        return bundled[str(path)]
    if p.is_dir():
        raise InvalidConfigError(f"{path} is a directory; give a .json or .toml file")
    raise InvalidConfigError(
        f"file not found: {path}; give a .json/.toml path or a bundled example: "
        f"{', '.join(bundled)}"
    )


def load_framework(path: str | Path) -> GeneralizedFramework:
    """Load a framework description file (``.json`` or ``.toml``) or a bundled example."""
    return framework_from_dict(read_structured_file(resolve_framework_path(path)))
