"""``hmas reproduce`` draws an experiment's figures in the background (:class:`FigureLane`)
while the next experiment runs, when a pool does the runs (issue 18); the results, figures,
statuses and error paths are those of the in-driver drawing."""

from __future__ import annotations

import errno
import json
import os
import signal
import sys
import time
import types
from datetime import datetime
from pathlib import Path

import pytest

from hmas.campaign import CampaignOptions
from hmas.cli.reproduce import reproduce
from hmas.errors import InvalidConfigError
from hmas.report import experiments as pres
from hmas.report.comparison import Section, info
from hmas.scenarios.registry import Experiment, register, unregister, write_results

POOL = CampaignOptions(backend="process", workers=1, progress=False)
SERIAL = CampaignOptions(backend="serial", progress=False)
NAMES = ("toy_lane_a", "toy_lane_b")
DRAW_S = 0.5  # each toy figure takes this long [s]
PARENT = os.getpid()


def _run(ctx) -> dict:
    (ctx.out / "ran_at.txt").write_text(repr(time.time()))
    return write_results(ctx.out, {"seed": ctx.seed, "figures": []}, indent=1)


def _figures(results: dict, out: Path) -> list[Path]:
    seed = results["seed"]
    if seed == 13:
        raise RuntimeError("toy figure broke")
    if seed == 17:
        raise OSError(errno.ENOSPC, "No space left on device")
    if seed == 19 and os.getpid() != PARENT:
        os._exit(3)  # the lane's process dies; the driver draws instead
    if seed in (29, 31) and os.getpid() != PARENT and out.name == NAMES[-1]:
        (out / "hung_pid.txt").write_text(str(os.getpid()))
        if seed == 31:
            time.sleep(1.0)  # the driver is waiting for these figures by now
            os.kill(PARENT, signal.SIGINT)  # Ctrl-C in the driver while the lane hangs
        time.sleep(3600)  # the lane's process hangs
    if seed == 23 and os.getpid() != PARENT and out.name == NAMES[-1]:
        time.sleep(2.0)  # the driver is waiting for these figures by now
        os.kill(PARENT, signal.SIGINT)  # Ctrl-C in the driver while it waits
    time.sleep(DRAW_S)
    path = out / "toy.txt"
    path.write_text(f"{seed} {os.getpid()} {time.time()!r}")
    return [path]


def _section(results: dict, out: Path) -> Section:
    return Section(out.name, "Lane toy", [info("seed", "", None, results["seed"])],
                   [out / f for f in results["figures"]], "")


@pytest.fixture()
def lane_toys(monkeypatch):
    mod = types.ModuleType("toy_lane_presenter")
    mod.figures, mod.section = _figures, _section
    monkeypatch.setitem(sys.modules, mod.__name__, mod)
    for n in NAMES:
        monkeypatch.setitem(pres.PRESENTER_MODULES, n, mod.__name__)
        register(Experiment(n, "Lane toy", _run, None, defaults={"runs": 1}, results_indent=1))
    yield list(NAMES)
    for n in NAMES:
        unregister(n)


def _meta(out: Path, n: str) -> dict:
    return json.loads((out / n / "meta.json").read_text())


def _epoch(iso: str) -> float:
    return datetime.fromisoformat(iso).timestamp()


def test_the_next_experiment_runs_while_the_figures_are_drawn(tmp_path, lane_toys):
    out, status = reproduce(lane_toys, out=tmp_path / "o", seed=2, options=POOL)
    assert list(status) == lane_toys and set(status.values()) == {"ok"}
    a, b = (_meta(out, n) for n in lane_toys)
    assert a["figures_in_background"] and b["figures_in_background"]
    assert a["figures_s"] >= DRAW_S and b["figures_s"] >= DRAW_S
    # b ran before a's figures were done (drawn in another process), and a's wall time
    # covers its drawing
    ran_b = float((out / lane_toys[1] / "ran_at.txt").read_text())
    drawn_a = float((out / lane_toys[0] / "toy.txt").read_text().split()[2])
    assert ran_b < drawn_a
    assert int((out / lane_toys[0] / "toy.txt").read_text().split()[1]) != os.getpid()
    assert a["wall_time_s"] >= a["figures_s"]
    assert abs(_epoch(a["finished"]) - drawn_a) < 0.5
    for n in lane_toys:
        assert json.loads((out / n / "results.json").read_text()) == {"seed": 2,
                                                                      "figures": ["toy.txt"]}
    assert json.loads((out / "status.json").read_text()) == {n: "ok" for n in lane_toys}


def test_serial_backend_draws_in_the_driver_in_order(tmp_path, lane_toys):
    out, status = reproduce(lane_toys, out=tmp_path / "o", seed=2, options=SERIAL)
    assert set(status.values()) == {"ok"}
    a = _meta(out, lane_toys[0])
    assert a["figures_in_background"] is False
    ran_b = float((out / lane_toys[1] / "ran_at.txt").read_text())
    assert ran_b > float((out / lane_toys[0] / "toy.txt").read_text().split()[2])


def test_a_figure_error_in_the_lane_fails_only_that_experiment(tmp_path, lane_toys):
    out, status = reproduce(lane_toys, out=tmp_path / "o", seed=13, options=POOL)
    for n in lane_toys:
        assert status[n].startswith("failed: figures: RuntimeError: toy figure broke")
        assert "toy figure broke" in (out / n / "figure_error.txt").read_text()
        assert json.loads((out / n / "results.json").read_text())["figures"] == []
        assert _meta(out, n)["figure_error"].startswith("figures:")


def test_an_output_fault_in_the_lane_stops_reproduce(tmp_path, lane_toys):
    with pytest.raises(InvalidConfigError, match="while drawing the figures"):
        reproduce(lane_toys, out=tmp_path / "o", seed=17, options=POOL)
    st = json.loads((tmp_path / "o" / "status.json").read_text())
    assert st[lane_toys[0]].startswith("failed: ")
    assert _meta(tmp_path / "o", lane_toys[0])["seed"] == 17  # results beside their meta


def test_an_interrupt_while_waiting_for_the_figures_leaves_them_pending(tmp_path, lane_toys):
    # a previous run left "ok" for both: the interrupted one must not keep it
    out = tmp_path / "o"
    out.mkdir()
    (out / "status.json").write_text(json.dumps({n: "ok" for n in lane_toys}))
    with pytest.raises(KeyboardInterrupt):
        reproduce(lane_toys, out=out, seed=23, options=POOL)
    st = json.loads((out / "status.json").read_text())
    assert st[lane_toys[-1]].startswith("failed: interrupted while drawing the figures")
    assert st[lane_toys[0]] == "ok" and _meta(out, lane_toys[0])["figures_in_background"]


def test_a_dead_lane_process_leaves_the_drawing_to_the_driver(tmp_path, lane_toys):
    out, status = reproduce(lane_toys, out=tmp_path / "o", seed=19, options=POOL)
    assert set(status.values()) == {"ok"}
    for n in lane_toys:
        assert int((out / n / "toy.txt").read_text().split()[1]) == os.getpid()
        assert _meta(out, n)["figures_in_background"] is False


def test_the_source_hash_names_the_tree_and_meta_records_it(tmp_path, lane_toys):
    import shutil

    import hmas
    from hmas.cli.reproduce import git_commit, source_identity, source_sha256

    pkg = Path(hmas.__file__).parent
    copy = tmp_path / "hmas"
    shutil.copytree(pkg, copy, ignore=shutil.ignore_patterns("__pycache__"))
    assert source_sha256(copy) == source_sha256(copy) == source_sha256(pkg)
    (copy / "geometry" / "__init__.py").write_bytes(
        (copy / "geometry" / "__init__.py").read_bytes() + b"\n")
    assert source_sha256(copy) != source_sha256(pkg)
    assert git_commit(copy) is None  # an untracked copy names no commit
    out, _ = reproduce(lane_toys[:1], out=tmp_path / "o", seed=2, options=SERIAL)
    meta = _meta(out, lane_toys[0])
    assert meta["source_sha256"] == source_identity()["source_sha256"]  # once per process
    assert len(meta["source_sha256"]) == 64 and int(meta["source_sha256"], 16) >= 0
    assert meta["git_commit"] == git_commit(pkg)


def test_the_bench_row_reads_the_figure_times(tmp_path, lane_toys):
    from hmas.bench.bench_reproduce import reproduce_wall_times

    out, _ = reproduce(lane_toys, out=tmp_path / "o", seed=2, options=SERIAL)
    figs = reproduce_wall_times(out, "figures_s")
    assert set(figs) == set(lane_toys) and all(v >= DRAW_S for v in figs.values())
    walls = reproduce_wall_times(out)
    assert all(walls[n] >= figs[n] for n in lane_toys)


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


@pytest.fixture()
def alarm():
    """Fail (not hang) a test that would hang: SIGALRM after 60 s raises in the test."""
    def ring(*_):
        raise RuntimeError("the test hung for 60 s")

    old = signal.signal(signal.SIGALRM, ring)
    signal.alarm(60)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


def test_a_hung_lane_is_given_up_and_the_driver_draws(tmp_path, lane_toys, monkeypatch, alarm):
    """The lane's process hangs on the last experiment's figures: past the lane's timeout (2 s
    here) the process is killed and the driver draws them; every status is ``ok``."""
    import hmas.cli.reproduce as rep

    monkeypatch.setattr(rep, "LANE_TIMEOUT_S", 2.0)
    t0 = time.perf_counter()
    out, status = reproduce(lane_toys, out=tmp_path / "o", seed=29, options=POOL)
    assert time.perf_counter() - t0 < 30.0
    assert set(status.values()) == {"ok"}
    last = out / lane_toys[-1]
    assert int((last / "toy.txt").read_text().split()[1]) == os.getpid()
    assert _meta(out, lane_toys[-1])["figures_in_background"] is False
    assert _gone(int((last / "hung_pid.txt").read_text()))


def test_an_interrupt_while_the_lane_hangs_does_not_hang(tmp_path, lane_toys, alarm):
    """Ctrl-C while the driver waits for a lane that hangs: the interrupt comes through, the
    figures stay pending in ``status.json``, and the lane's process is terminated (before,
    closing the lane waited for it forever)."""
    out = tmp_path / "o"
    with pytest.raises(KeyboardInterrupt):
        reproduce(lane_toys, out=out, seed=31, options=POOL)
    st = json.loads((out / "status.json").read_text())
    assert st[lane_toys[-1]].startswith("failed: interrupted while drawing the figures")
    assert _gone(int((out / lane_toys[-1] / "hung_pid.txt").read_text()))
