"""Bad inputs across the CLI and the API (issue 15): every one is refused with a typed
:class:`hmas.errors.HmasError` (API) or one ``hmas: error:`` line and exit code 2 (CLI), and
the message names what was wrong (``match``). A few inputs are not errors but must not give a
silently wrong result; they have their own check (kind ``flag``).

The table in ``docs/reliability.md`` is generated from :data:`CASES` (``python
tests/test_reliability_inputs.py --write`` writes it) and
:func:`test_docs_table_is_generated_from_the_cases` keeps the two equal, so every row of the
document is a case run here.
"""

from __future__ import annotations

import json
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import campaign_toys as toys
from hmas import errors as E
from hmas.cli import main

DOCS = Path(__file__).resolve().parents[1] / "docs" / "reliability.md"
BEGIN, END = "<!-- inputs table: begin (generated) -->", "<!-- inputs table: end -->"


@dataclass(frozen=True)
class Case:
    """One bad input: ``cli`` argv (``{d}`` = a folder of prepared files), an ``api`` call
    that must raise ``error``, or a ``flag`` call that must return True."""

    id: str
    surface: str          # "cli" | "api" | "flag"
    what: str             # the bad input, for the table
    run: tuple | Callable  # argv for cli, zero-argument callable otherwise
    match: str            # must appear in the message (names the field / the limit)
    error: type = E.HmasError


# ----------------------------------------------------------------------------- files


def _fw_json(**over) -> str:
    base = {"agents": [{"kind": "point3", "position": [0, 0, 0]},
                       {"kind": "point3", "position": [1, 0, 0]},
                       {"kind": "point3", "position": [0, 1, 0]}],
            "edges": [[0, 1], [1, 2], [2, 0]]}
    base.update(over)
    return json.dumps(base)


def _agent(k: int, **a) -> list:
    ag = [{"kind": "point3", "position": [0, 0, 0]}, {"kind": "point3", "position": [1, 0, 0]},
          {"kind": "point3", "position": [0, 1, 0]}]
    ag[k] = {**ag[k], **a}
    return ag


FILES = {
    "garbage.json": b"\xff\xfe\x00garbage\x81\x82",
    "bad.json": b"{\"agents\": [",
    "bad.toml": b"agents = [[[",
    "list.json": b"[1, 2, 3]",
    "no_agents.json": json.dumps({"edges": [[0, 1]]}).encode(),
    "unknown_key.json": _fw_json(colour="red").encode(),
    "so_beside_kind.json": _fw_json(agents=_agent(0, S_o=[[0], [0], [1]])).encode(),
    "so_without_sp.json": _fw_json(agents=[{"S_o": [[0], [0], [1]], "position": [0, 0, 0]},
                                           *_agent(0)[1:]]).encode(),
    "float_edge.json": _fw_json(edges=[[0.7, 1], [1, 2], [2, 0]]).encode(),
    "edge_range.json": _fw_json(edges=[[0, 5], [1, 2], [2, 0]]).encode(),
    "self_loop.json": _fw_json(edges=[[0, 0], [1, 2], [2, 0]]).encode(),
    "dup_edge.json": _fw_json(edges=[[0, 1], [0, 1], [2, 0]]).encode(),
    "bad_pair.json": _fw_json(edges=[[0, 1, 2]]).encode(),
    "unknown_name.json": _fw_json(edges=[["a", "b"]]).encode(),
    "no_edges.json": _fw_json(edges=[]).encode(),
    "kind.json": _fw_json(agents=_agent(0, kind="submarine")).encode(),
    "pos4.json": _fw_json(agents=_agent(1, position=[1, 0, 0, 0])).encode(),
    "pos_str.json": _fw_json(agents=_agent(1, position="here")).encode(),
    "quat.json": _fw_json(agents=_agent(1, quaternion=[2, 0, 0, 0])).encode(),
    "yaw.json": _fw_json(agents=_agent(1, yaw="north")).encode(),
    "dep_sp.json": _fw_json(agents=[{"S_p": [[1, 1], [0, 0], [0, 0]], "position": [0, 0, 0]},
                                    *_agent(0)[1:]]).encode(),
    "disconnected.json": json.dumps({"agents": _agent(0) + [{"kind": "point3",
                                                            "position": [5, 5, 5]}],
                                     "edges": [[0, 1], [1, 2]]}).encode(),
    "coincident.json": _fw_json(agents=_agent(1, position=[0, 0, 0])).encode(),
    "huge.json": _fw_json(agents=_agent(1, position=[1e308, 0, 0])).encode(),
    "nan.toml": (b"edges = [[0, 1], [1, 2], [2, 0]]\n"
                 b"[[agents]]\nkind = 'point3'\nposition = [nan, 0, 0]\n"
                 b"[[agents]]\nkind = 'point3'\nposition = [1, 0, 0]\n"
                 b"[[agents]]\nkind = 'point3'\nposition = [0, 1, 0]\n"),
    "afile": b"x",
    "cfg_unknown_table.toml": b"[nothing]\nruns = 3\n",
    "cfg_unknown_key.toml": b"[toy]\nrunz = 3\n",
    "cfg_type.toml": b"[toy]\nruns = 'many'\n",
    "cfg_garbage.toml": b"\xff\xfe[[[",
    "cfg_empty_teams.toml": b"[localization_distributed]\nn_seekers = []\n",
}


def _prepare(d: Path) -> None:
    for name, data in FILES.items():
        (d / name).write_bytes(data)
    (d / "empty").mkdir(exist_ok=True)
    media = d / "media_garbage" / "landing"
    media.mkdir(parents=True, exist_ok=True)
    (media / "results.json").write_bytes(bytes(range(256)) * 8)
    media_list = d / "media_list" / "landing"
    media_list.mkdir(parents=True, exist_ok=True)
    (media_list / "results.json").write_text("[1, 2]")
    n = 100_000  # hmas rigidity on 10^5 agents: refused from the counts, before building
    (d / "huge_n.json").write_text(json.dumps({
        "agents": [{"kind": "uav", "position": [k, 0, 0]} for k in range(n)],
        "edges": [[k, k + 1] for k in range(n - 1)]}))
    media_trace = d / "media_trace" / "landing"
    media_trace.mkdir(parents=True, exist_ok=True)
    (media_trace / "results.json").write_text(json.dumps({"simulation": {"trace": {"t": 1}}}))


# ----------------------------------------------------------------------------- API helpers


def _fw(n: int = 3):
    from hmas.rigidity import GeneralizedFramework, SensingGraph

    g = SensingGraph.from_edges(n, [(i, (i + 1) % n) for i in range(n)])
    return GeneralizedFramework.homogeneous("R3", g, np.random.default_rng(0).uniform(
        -1, 1, (n, 3)))


def _seekers():
    rng = np.random.default_rng(1)
    S = rng.uniform(-5, 5, (4, 3))
    t = np.array([1.0, 2.0, 3.0])
    return S, (t - S) / np.linalg.norm(t - S, axis=1)[:, None]


def _call(fn_name: str, *args, **kw):
    def run():
        import importlib

        parts = fn_name.split(".")
        for k in range(len(parts), 0, -1):  # longest importable module, then attributes
            try:
                obj = importlib.import_module(".".join(parts[:k]))
            except ModuleNotFoundError:
                continue
            for name in parts[k:]:
                obj = getattr(obj, name)
            return obj(*args, **kw)
        raise ModuleNotFoundError(fn_name)
    return run


def _rig(name: str):
    return f"hmas.rigidity.{name}"


def _loc(name: str):
    return f"hmas.estimation.localization.{name}"


def _lazy(build: Callable[[], Callable]):
    """A case whose arguments are built when it runs (not at import)."""
    return lambda: build()()


def _mcap_pose_nan() -> None:
    import tempfile

    from hmas.interop.mcap_log import McapLogger

    with tempfile.TemporaryDirectory() as d, McapLogger(Path(d) / "x.mcap") as log:
        log.log_pose("/p", 0.0, [float("nan"), 0, 0])


def _formation_simulate_with(start) -> Callable:
    from hmas.sim.systems.formation import SimSettings, Team, sa_controller, simulate

    team = Team.build(["ugv", "ugv", "ugv", "uav", "uav"],
                      [[0, 0, 0], [4, 0, 0], [2, 3, 0], [1, 1, 2], [3, 1, 2.5]],
                      [(0, 1), (1, 2), (2, 0), (3, 4), (3, 0), (3, 2), (4, 1), (4, 2)],
                      undirected=True)
    return lambda: simulate(team, sa_controller(team, k_c=2.0), start,
                            np.random.default_rng(4), SimSettings(dt=0.05, horizon=1.0))


def _reversed_bearings_are_not_converged() -> bool:
    from hmas.estimation.localization import iwls, localize_batch

    S, b = _seekers()
    r = iwls(S, -b, 0.01)
    rb = localize_batch(S, np.stack([b, -b]), 0.01)
    return (not r.converged and r.behind == (0, 1, 2, 3) and not r.in_front
            and list(rb.status) == [0, 7] and not rb.converged[1])


def _near_collinear_is_flagged() -> bool:
    from hmas.rigidity import GeneralizedFramework, SensingGraph, analyze

    fw = GeneralizedFramework.homogeneous(
        "R2", SensingGraph.from_edges(3, [(0, 1), (1, 2)]),
        np.array([[0, 0], [1, 0], [2, 3e-6]], float))
    rep = analyze(fw)
    return (not rep.infinitesimally_rigid and rep.trivial_dim == 3 and rep.kernel_dim == 4
            and rep.near_degenerate and rep.to_dict()["near_degenerate"] is True)


def _picklable_needed():
    from hmas.campaign import CampaignOptions, run_campaign

    return run_campaign("x", lambda c, i, s: {}, {}, 2, 0, "/tmp/never-created.db",
                        CampaignOptions(progress=False))


def _huge_framework():
    from hmas.bench.bench_rigidity import large_random_framework
    from hmas.rigidity import analyze

    return analyze(large_random_framework(20_000))


def _garbage_store(tmp: Path):
    from hmas.campaign import ResultStore

    f = tmp / "garbage.db"
    f.write_bytes(b"not sqlite" * 100)
    return ResultStore(f)


# ----------------------------------------------------------------------------- the table

TOY = ("--backend", "serial", "--no-progress")

CASES: list[Case] = [
    # --- hmas rigidity
    Case("rig-missing", "cli", "`hmas rigidity` on a missing file", ("rigidity", "{d}/nope.json"),
         "file not found"),
    Case("rig-dir", "cli", "`hmas rigidity` on a folder", ("rigidity", "{d}/empty"),
         "is a directory"),
    Case("rig-binary", "cli", "framework file of binary garbage",
         ("rigidity", "{d}/garbage.json"), "garbage.json"),
    Case("rig-json", "cli", "truncated JSON", ("rigidity", "{d}/bad.json"), "JSON"),
    Case("rig-toml", "cli", "broken TOML", ("rigidity", "{d}/bad.toml"), "TOML"),
    Case("rig-list", "cli", "JSON list instead of a table", ("rigidity", "{d}/list.json"),
         "list.json"),
    Case("rig-no-agents", "cli", "no `agents`", ("rigidity", "{d}/no_agents.json"), "agents"),
    Case("rig-unknown-key", "cli", "unknown top-level key", ("rigidity", "{d}/unknown_key.json"),
         "colour"),
    Case("rig-so-kind", "cli", "`S_o` beside `kind`", ("rigidity", "{d}/so_beside_kind.json"),
         "'S_o' given beside 'kind'"),
    Case("rig-so-alone", "cli", "`S_o` without `S_p`", ("rigidity", "{d}/so_without_sp.json"),
         "'S_o' given without 'S_p'"),
    Case("rig-float-edge", "cli", "edge index 0.7", ("rigidity", "{d}/float_edge.json"),
         "index or a name"),
    Case("rig-edge-range", "cli", "edge index out of range", ("rigidity", "{d}/edge_range.json"),
         "out of range"),
    Case("rig-self-loop", "cli", "self loop", ("rigidity", "{d}/self_loop.json"), "self loop"),
    Case("rig-dup-edge", "cli", "duplicate edge", ("rigidity", "{d}/dup_edge.json"),
         "duplicate"),
    Case("rig-bad-pair", "cli", "edge of three indices", ("rigidity", "{d}/bad_pair.json"),
         "pair"),
    Case("rig-unknown-name", "cli", "edge naming an unknown agent",
         ("rigidity", "{d}/unknown_name.json"), "unknown agent name"),
    Case("rig-no-edges", "cli", "no edges", ("rigidity", "{d}/no_edges.json"), "no edges"),
    Case("rig-kind", "cli", "unknown agent kind", ("rigidity", "{d}/kind.json"), "submarine"),
    Case("rig-pos4", "cli", "position of 4 coordinates", ("rigidity", "{d}/pos4.json"),
         "position"),
    Case("rig-pos-str", "cli", "position given as a string", ("rigidity", "{d}/pos_str.json"),
         "position"),
    Case("rig-quat", "cli", "non-unit quaternion", ("rigidity", "{d}/quat.json"), "quaternion"),
    Case("rig-yaw", "cli", "yaw given as a string", ("rigidity", "{d}/yaw.json"), "yaw"),
    Case("rig-dep-sp", "cli", "`S_p` with dependent columns", ("rigidity", "{d}/dep_sp.json"),
         "column rank"),
    Case("rig-disconnected", "cli", "disconnected sensing graph",
         ("rigidity", "{d}/disconnected.json"), "connected"),
    Case("rig-coincident", "cli", "two agents at one position",
         ("rigidity", "{d}/coincident.json"), "same position"),
    Case("rig-huge", "cli", "coordinate 1e308", ("rigidity", "{d}/huge.json"), "coordinate"),
    Case("rig-1e5", "cli", "`hmas rigidity` on 10^5 agents (600 000 command dofs)",
         ("rigidity", "{d}/huge_n.json"), "accepts up to 100000 command dofs"),
    Case("rig-dense-big", "cli", "`--method dense` on 10^5 agents",
         ("rigidity", "{d}/huge_n.json", "--method", "dense"), "method='dense'"),
    Case("rig-nan", "cli", "NaN position (TOML `nan`)", ("rigidity", "{d}/nan.toml"), "NaN"),
    # --- hmas reproduce (toy experiment)
    Case("rep-unknown", "cli", "unknown experiment", ("reproduce", "nosuch", *TOY),
         "unknown experiment"),
    Case("rep-runs0", "cli", "`--runs 0`", ("reproduce", "toy", "--runs", "0", *TOY), "--runs"),
    Case("rep-seed-neg", "cli", "`--seed -1`", ("reproduce", "toy", "--seed", "-1", *TOY),
         "--seed"),
    Case("rep-resume-no-out", "cli", "`--resume` without `--out`",
         ("reproduce", "toy", "--resume", *TOY), "--out"),
    Case("rep-retry-no-resume", "cli", "`--retry-failed` without `--resume`",
         ("reproduce", "toy", "--retry-failed", "--out", "{d}/o1", *TOY), "resume"),
    Case("rep-out-file", "cli", "`--out` is a file",
         ("reproduce", "toy", "--out", "{d}/afile", *TOY), "is a file"),
    Case("rep-out-under-file", "cli", "`--out` under a file",
         ("reproduce", "toy", "--out", "{d}/afile/sub", *TOY), "--out"),
    Case("rep-cfg-missing", "cli", "`--config` missing file",
         ("reproduce", "toy", "--config", "{d}/nope.toml", *TOY), "nope.toml"),
    Case("rep-cfg-garbage", "cli", "`--config` of binary garbage",
         ("reproduce", "toy", "--config", "{d}/cfg_garbage.toml", *TOY), "cfg_garbage.toml"),
    Case("rep-cfg-table", "cli", "`--config` unknown table",
         ("reproduce", "toy", "--config", "{d}/cfg_unknown_table.toml", *TOY), "nothing"),
    Case("rep-cfg-key", "cli", "`--config` unknown key",
         ("reproduce", "toy", "--config", "{d}/cfg_unknown_key.toml", *TOY), "runz"),
    Case("rep-cfg-type", "cli", "`--config` wrong type",
         ("reproduce", "toy", "--config", "{d}/cfg_type.toml", *TOY), "runs"),
    Case("rep-workers0", "cli", "`--workers 0`", ("reproduce", "toy", "--workers", "0",
                                                  "--no-progress"), "workers"),
    Case("rep-workers-huge", "cli", "`--workers 100000`",
         ("reproduce", "toy", "--workers", "100000", "--no-progress"), "too many"),
    Case("rep-chunk0", "cli", "`--chunk-size 0`",
         ("reproduce", "toy", "--chunk-size", "0", *TOY), "chunk_size"),
    Case("rep-address", "cli", "`--address` with the process backend",
         ("reproduce", "toy", "--address", "tcp://h:1", "--no-progress"), "dask"),
    Case("rep-address-format", "cli", "malformed Dask `--address` (no port)",
         ("reproduce", "toy", "--backend", "dask", "--address", "notaurl", "--no-progress"),
         "is not [scheme://]host:port"),
    Case("rep-out-empty", "cli", "`--out \"\"` (would be the current folder)",
         ("reproduce", "toy", "--out", "", *TOY), "--out is empty"),
    Case("rep-runs-huge", "cli", "`--runs 10^20` (checked against the experiment's bound)",
         ("reproduce", "localization", "--quick", "--runs", "100000000000000000000",
          "--out", "{d}/o_runs", *TOY), "must be <= 1000000"),
    Case("rep-cfg-device", "cli", "`--config /dev/null` (not a regular file)",
         ("reproduce", "toy", "--config", "/dev/null", *TOY), "not a regular file"),
    Case("rep-cfg-empty-list", "cli", "`n_seekers = []` in `--config`",
         ("reproduce", "localization_distributed", "--quick", "--config",
          "{d}/cfg_empty_teams.toml", "--out", "{d}/o_teams", *TOY), "n_seekers"),
    # --- report / media / bench / mavlink
    Case("report-empty", "cli", "`hmas report` on an empty folder", ("report", "{d}/empty"),
         "holds no results"),
    Case("media-garbage", "cli", "`hmas media` on a folder of garbage",
         ("media", "{d}/media_garbage"), "cannot read"),
    Case("media-list", "cli", "`hmas media`: results.json is a JSON list",
         ("media", "{d}/media_list"), "not the object"),
    Case("media-trace", "cli", "`hmas media`: damaged trace", ("media", "{d}/media_trace"),
         "lacks t/p/p_t"),
    Case("bench-only", "cli", "`hmas bench --only` unknown name",
         ("bench", "--only", "nosuchbench"), "nosuchbench"),
    Case("bench-json-dir", "cli", "`hmas bench --json` in a missing folder",
         ("bench", "--json", "{d}/missing/b.json"), "does not exist"),
    Case("bench-json-empty", "cli", "`hmas bench --json \"\"`", ("bench", "--json", ""),
         "--json is empty"),
    Case("bench-json-under-file", "cli", "`hmas bench --json` under a file (before measuring)",
         ("bench", "--only", "campaign_overhead_pool", "--quick", "--json", "{d}/afile/b.json"),
         "is a file, not a folder"),
    Case("bench-json-unwritable", "cli", "`hmas bench --json` in a folder it cannot write "
         "(`/sys`; before measuring)",
         ("bench", "--only", "campaign_overhead_pool", "--quick", "--json", "/sys/hmas-b.json"),
         "cannot write there"),
    Case("media-nothing", "cli", "`hmas media --no-mcap --no-animation`",
         ("media", "{d}/media_list", "--no-mcap", "--no-animation"), "leave nothing"),
    Case("mav-summary", "cli", "`hmas mavlink land --summary` under a file (before flying)",
         ("mavlink", "land", "--connection", "udpin:127.0.0.1:14999", "--summary",
          "{d}/afile/s.json"), "--summary"),
    Case("mav-summary-dir", "cli", "`hmas mavlink land --summary` is a folder",
         ("mavlink", "land", "--connection", "udpin:127.0.0.1:14999", "--summary",
          "{d}/empty"), "is a directory"),
    Case("mav-mcap", "cli", "`hmas mavlink sim --log-mcap` under a file",
         ("mavlink", "sim", "--connection", "udpout:127.0.0.1:14999", "--log-mcap",
          "{d}/afile/x.mcap"), "--log-mcap"),
    Case("mav-connection", "cli", "malformed `--connection`",
         ("mavlink", "land", "--connection", "carrier-pigeon"), "connection"),
    # --- rigidity API
    Case("api-edge-float", "api", "`SensingGraph.from_edges(3, [(0.7, 1)])`",
         _call(_rig("SensingGraph.from_edges"), 3, [(0.7, 1)]), "non-integer endpoint",
         E.InvalidInputError),
    Case("api-edge-float-array", "api", "`SensingGraph(3, [[0, 1.9]])`",
         _call(_rig("SensingGraph"), 3, np.array([[0, 1.9]])), "non-integer endpoint",
         E.InvalidInputError),
    Case("api-edge-str", "api", "edge endpoints as strings",
         _call(_rig("SensingGraph.from_edges"), 3, [("a", "b")]), "integer agent indices",
         E.InvalidInputError),
    Case("api-edge-nan", "api", "edge endpoint NaN",
         _call(_rig("SensingGraph.from_edges"), 3, [(np.nan, 1)]), "non-integer endpoint",
         E.InvalidInputError),
    Case("api-graph-n", "api", "`SensingGraph(2.5, ...)`",
         _call(_rig("SensingGraph"), 2.5, np.array([[0, 1]])), "integer", E.InvalidInputError),
    Case("api-matrix-size", "api", "`rigidity_matrix(framework, graph of 5 agents)` (3 agents)",
         _lazy(lambda: _call(_rig("rigidity_matrix"), _fw(3),
                             __import__("hmas.rigidity", fromlist=["x"]).complete_graph(5))),
         "the graph has 5 agents but the framework has 3", E.InvalidInputError),
    Case("api-bearings-size", "api", "`bearings(framework, graph of 4 agents)`",
         _lazy(lambda: _call(_rig("bearings"), _fw(3),
                             __import__("hmas.rigidity", fromlist=["x"]).complete_graph(4))),
         "same agents", E.InvalidInputError),
    Case("api-matrix-type", "api", "`rigidity_matrix(\"fw\")`",
         _call(_rig("rigidity_matrix"), "fw"), "GeneralizedFramework", E.InvalidInputError),
    Case("api-analyze-type", "api", "`analyze([1, 2])`", _call(_rig("analyze"), [1, 2]),
         "GeneralizedFramework", E.InvalidInputError),
    Case("api-equivalent-type", "api", "`bearing_equivalent(fw, \"x\")`",
         _lazy(lambda: _call(_rig("bearing_equivalent"), _fw(), "x")), "GeneralizedFramework",
         E.InvalidInputError),
    Case("api-trivial-type", "api", "`trivial_motions(None)`",
         _call(_rig("trivial_motions"), None), "GeneralizedFramework", E.InvalidInputError),
    Case("api-method", "api", "`analyze(fw, method=\"qr\")`",
         _lazy(lambda: _call(_rig("analyze"), _fw(), method="qr")), "accepted",
         E.InvalidConfigError),
    Case("api-rel-tol", "api", "`analyze(fw, rel_tol=2.0)`",
         _lazy(lambda: _call(_rig("analyze"), _fw(), rel_tol=2.0)), "rel_tol",
         E.InvalidConfigError),
    Case("api-rel-tol-str", "api", "`analyze(fw, rel_tol=\"x\")`",
         _lazy(lambda: _call(_rig("analyze"), _fw(), rel_tol="x")), "rel_tol",
         E.InvalidConfigError),
    Case("api-so-alone", "api", "`actuation_of({\"S_o\": ...})` without `S_p`",
         _call(_rig("actuation_of"), {"S_o": [[0], [0], [1]]}), "S_p", E.InvalidConfigError),
    Case("api-kind-mapping", "api", "`actuation_of({\"kind\": \"uav\", \"S_p\": ...})`",
         _call(_rig("actuation_of"), {"kind": "uav", "S_p": np.eye(3)}), "kind",
         E.InvalidConfigError),
    Case("api-pos-nan", "api", "framework positions with NaN",
         _lazy(lambda: _call(_rig("GeneralizedFramework.homogeneous"), "R3", _fw().graph,
                             np.array([[0, 0, 0], [np.nan, 0, 0], [0, 1, 0]]))), "NaN",
         E.InvalidInputError),
    Case("api-pos-shape", "api", "positions of the wrong shape",
         _lazy(lambda: _call(_rig("GeneralizedFramework.homogeneous"), "R3", _fw().graph,
                             np.zeros((4, 3)))), "positions must be shaped",
         E.InvalidInputError),
    Case("api-huge", "api", "`analyze` on 20 000 fully actuated agents (120 000 dofs)",
         _huge_framework, "accepts up to", E.InvalidConfigError),
    Case("api-dense-huge", "api", "`analyze(method=\"dense\")` above its limit",
         _lazy(lambda: _call(_rig("analyze"), __import__(
             "hmas.bench.bench_rigidity", fromlist=["x"]).large_random_framework(600),
             method="dense")), "method='dense'", E.InvalidConfigError),
    # --- localization API
    Case("api-iwls-str", "api", "`iwls(\"abc\", ...)`",
         _lazy(lambda: _call(_loc("iwls"), "abc", _seekers()[1], 0.01)), "seekers",
         E.InvalidInputError),
    Case("api-iwls-ragged", "api", "ragged seeker list",
         _lazy(lambda: _call(_loc("iwls"), [[1, 2], [3]], _seekers()[1], 0.01)), "seekers",
         E.InvalidInputError),
    Case("api-iwls-sizes", "api", "3 bearings for 4 seekers",
         _lazy(lambda: _call(_loc("iwls"), _seekers()[0], _seekers()[1][:3], 0.01)),
         "bearings must be shaped", E.InvalidInputError),
    Case("api-iwls-sigma", "api", "`sigma=\"x\"`",
         _lazy(lambda: _call(_loc("iwls"), *_seekers(), "x")), "sigma", E.InvalidInputError),
    Case("api-iwls-sigma-neg", "api", "`sigma=-1`",
         _lazy(lambda: _call(_loc("iwls"), *_seekers(), -1.0)), "sigma", E.InvalidInputError),
    Case("api-iwls-eps", "api", "`eps=\"x\"`",
         _lazy(lambda: _call(_loc("iwls"), *_seekers(), 0.01, eps="x")), "eps",
         E.InvalidInputError),
    Case("api-iwls-initial", "api", "`initial=\"abc\"`",
         _lazy(lambda: _call(_loc("iwls"), *_seekers(), 0.01, initial="abc")), "initial",
         E.InvalidInputError),
    Case("api-iwls-zero", "api", "zero-length bearing",
         _lazy(lambda: _call(_loc("iwls"), _seekers()[0], np.zeros((4, 3)), 0.01)),
         "zero length", E.MeasurementError),
    Case("api-iwls-nan", "api", "NaN bearing",
         _lazy(lambda: _call(_loc("iwls"), _seekers()[0], np.full((4, 3), np.nan), 0.01)),
         "NaN", E.MeasurementError),
    Case("api-iwls-one", "api", "a single seeker",
         _lazy(lambda: _call(_loc("iwls"), _seekers()[0][:1], _seekers()[1][:1], 0.01)),
         "at least 2 seekers", E.InvalidInputError),
    Case("api-batch-str", "api", "`localize_batch(seekers, \"abc\")`",
         _lazy(lambda: _call(_loc("localize_batch"), _seekers()[0], "abc", 0.01)), "bearings",
         E.InvalidInputError),
    Case("api-batch-seekers", "api", "batch seekers of the wrong shape",
         _lazy(lambda: _call(_loc("localize_batch"), np.zeros((5, 3)),
                             _seekers()[1][None], 0.01)), "seekers", E.InvalidInputError),
    # --- campaign API
    Case("api-workers0", "api", "`CampaignOptions(workers=0)`",
         _call("hmas.campaign.CampaignOptions", workers=0), "workers", E.InvalidConfigError),
    Case("api-address", "api", "`CampaignOptions(backend=\"dask\", address=\"tcp://h:port\")`",
         _call("hmas.campaign.CampaignOptions", backend="dask", address="tcp://h:port"),
         "host:port", E.InvalidConfigError),
    Case("api-tilting-mismatch", "api", "tilting `mismatch_pct = [-200]` (a negative mass)",
         _call("hmas.scenarios.config.from_mapping", __import__(
             "hmas.scenarios.tilting.config", fromlist=["x"]).TiltingConfig,
             {"mismatch_pct": [-200]}, "tilting"), "mismatch_pct", E.InvalidConfigError),
    Case("api-quat-shape", "api", "`quat_multiply([1, 0, 0], q)`",
         _call("hmas.geometry.quaternion.quat_multiply", [1, 0, 0], [1, 0, 0, 0]),
         "trailing shape (4,)", E.InvalidInputError),
    Case("api-skew-shape", "api", "`skew([1, 2])`", _call("hmas.geometry.so3.skew", [1, 2]),
         "trailing shape (3,)", E.InvalidInputError),
    Case("api-vee-shape", "api", "`vee(eye(2))`",
         _lazy(lambda: _call("hmas.geometry.so3.vee", np.eye(2))), "trailing shape (3, 3)",
         E.InvalidInputError),
    Case("api-cov-point", "api", "`theoretical_covariance` at a point of shape (2,)",
         _lazy(lambda: _call(_loc("theoretical_covariance"), np.zeros(2), _seekers()[0],
                             0.01)), "shaped (..., 3)", E.InvalidInputError),
    Case("api-reward-seekers", "api", "`reward_J` with seekers of shape (n, 2)",
         _lazy(lambda: _call(_loc("reward_J"), np.zeros(3), _seekers()[0][:, :2], 0.01)),
         "shaped (..., 3)", E.InvalidInputError),
    Case("api-tangent-negdef", "api", "`tangent_covariance` of a negative-definite matrix",
         _lazy(lambda: _call("hmas.geometry.noise.tangent_covariance", [1.0, 0, 0],
                             -np.eye(3))), "positive semi-definite", E.InvalidInputError),
    Case("api-sim-t0-nan", "api", "`Simulation(..., t0=nan)`",
         _lazy(lambda: _call("hmas.sim.Simulation", __import__("hmas.sim", fromlist=["x"])
                             .OdePlant(lambda x, u, p: -x, None, 0.01), np.ones(1),
                             t0=float("nan"))), "t0 must be a finite time",
         E.InvalidConfigError),
    Case("api-mcap-nan", "api", "`McapLogger.log_pose` with a NaN position",
         _lazy(lambda: _mcap_pose_nan), "p must be finite", E.InvalidInputError),
    Case("api-mc-target", "api", "`SeekerTeam.monte_carlo` with a target of shape (2,)",
         _lazy(lambda: lambda: __import__("hmas.sim.systems.active_sensing", fromlist=["x"])
               .SeekerTeam(_seekers()[0], sigma=0.01).monte_carlo(
                   np.zeros(2), np.random.default_rng(0), runs=3)),
         "target must be a point", E.InvalidInputError),
    Case("api-simulate-start", "api", "formation `simulate` with an array as the start",
         _lazy(lambda: _formation_simulate_with(np.zeros(3))), "start must be a Start",
         E.InvalidInputError),
    Case("api-backend", "api", "`CampaignOptions(backend=\"gpu\")`",
         _call("hmas.campaign.CampaignOptions", backend="gpu"), "accepted",
         E.InvalidConfigError),
    Case("api-runs-neg", "api", "`run_campaign(runs=-1)`",
         _call("hmas.campaign.run_campaign", "x", toys.toy_metrics, {}, -1, 0, ":memory:"),
         "runs", E.InvalidConfigError),
    Case("api-seed-str", "api", "`run_campaign(seed=\"x\")`",
         _call("hmas.campaign.run_campaign", "x", toys.toy_metrics, {}, 2, "x", ":memory:"),
         "seed", E.InvalidConfigError),
    Case("api-lambda", "api", "a lambda as run function (process pool)", _picklable_needed,
         "module level", E.InvalidConfigError),
    Case("api-derive-seed", "api", "`derive_seed(-1, 0)`",
         _call("hmas.campaign.derive_seed", -1, 0), "campaign_seed", E.InvalidConfigError),
    Case("api-config-hash", "api", "campaign config holding an object",
         _call("hmas.campaign.config_hash", {"x": object()}), "JSON", E.InvalidConfigError),
    Case("api-store-dir", "api", "`ResultStore(folder)`",
         _lazy(lambda: _call("hmas.campaign.ResultStore", Path(__file__).parent)),
         "is a directory", E.InvalidConfigError),
    # --- not errors, but never silently wrong
    Case("flag-reversed", "flag", "IWLS with every bearing reversed",
         _reversed_bearings_are_not_converged, "converged False, behind = all seekers"),
    Case("flag-near-collinear", "flag", "R² points 3e-6 off a line (issue example)",
         _near_collinear_is_flagged, "flexible, trivial_dim 3, near_degenerate"),
]


def _outcome(case: Case) -> str:
    if case.surface == "cli":
        return "exit 2, one line"
    if case.surface == "flag":
        return f"result: {case.match}"
    return case.error.__name__


# ----------------------------------------------------------------------------- tests


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    _prepare(d)
    toys.register_toy()
    from hmas.scenarios.registry import unregister

    yield d
    unregister(toys.TOY_NAME)


def test_enough_distinct_cases():
    ids = [c.id for c in CASES]
    assert len(ids) == len(set(ids))
    assert len(CASES) >= 60


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_refused(case, prepared, capsys, monkeypatch):
    monkeypatch.chdir(prepared)  # nothing may land in the source tree
    if case.surface == "cli":
        argv = [a.replace("{d}", str(prepared)) for a in case.run]
        code = main(argv)
        err = capsys.readouterr().err
        assert "Traceback" not in err
        assert code == 2, err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("hmas: error: "), err
        assert case.match in lines[0], lines[0]
    elif case.surface == "api":
        with pytest.raises(case.error) as exc:
            case.run()
        assert isinstance(exc.value, E.HmasError)
        assert case.match in str(exc.value), str(exc.value)
    else:
        assert case.run() is True


def docs_table() -> str:
    rows = ["| # | id | surface | bad input | outcome (asserted) | message names |",
            "|---|----|---------|-----------|--------------------|---------------|"]
    for k, c in enumerate(CASES, 1):
        names = "" if c.surface == "flag" else f"`{c.match}`".replace("|", "\\|")
        rows.append(f"| {k} | `{c.id}` | {c.surface.upper()} | {c.what} | {_outcome(c)} | "
                    f"{names} |")
    return "\n".join(rows)


def test_docs_table_is_generated_from_the_cases():
    text = DOCS.read_text()
    assert BEGIN in text and END in text, "docs/reliability.md lacks the generated table"
    current = text.split(BEGIN, 1)[1].split(END, 1)[0].strip()
    assert current == docs_table(), (
        "docs/reliability.md is out of date: run python tests/test_reliability_inputs.py "
        "--write")


def test_docs_fault_rows_name_existing_tests():
    import test_campaign_resume as resume
    import test_reliability_faults as faults

    names = set(re.findall(r"`(test_[a-z0-9_]+)`", DOCS.read_text()))
    assert names, "the fault table names no tests"
    here = {n for mod in (faults, resume) for n in dir(mod) if n.startswith("test_")} | {
        n for n in globals() if n.startswith("test_")}
    assert names <= here, sorted(names - here)


if __name__ == "__main__":  # pragma: no cover - regenerates the table of the document
    table = docs_table()
    if "--write" in sys.argv:
        text = DOCS.read_text()
        head, rest = text.split(BEGIN, 1)
        tail = rest.split(END, 1)[1]
        DOCS.write_text(f"{head}{BEGIN}\n{table}\n{END}{tail}")
    else:
        print(table)
