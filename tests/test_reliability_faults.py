"""Fault injection (issue 15): dead workers, kill -9, disk full, corrupted stores, read-only
outputs, closed pipes. Every fault ends in complete results (after ``--resume`` where the
process itself died) or one line on stderr and exit code 2, never a traceback.

The outcomes here are listed in ``docs/reliability.md``.
"""

from __future__ import annotations

import os
import signal
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest

from hmas.campaign import CampaignOptions, run_campaign, run_rng, shared_executor
from hmas.campaign.runner import WORKER_RETRIES
from hmas.errors import BackendUnavailableError

TESTS = Path(__file__).resolve().parent


# ----------------------------------------------------------------------------- toy runs
# module level, so that forked workers find them by reference


def toy_kill_once(config: dict, i: int, seed: int) -> dict:
    """Run ``config["victim"]`` SIGKILLs its own worker the first time it runs."""
    marker = Path(config["marker"])
    if i == config["victim"] and not marker.exists():
        marker.write_text("died once")
        os.kill(os.getpid(), signal.SIGKILL)
    return {"i": i, "x": float(run_rng(seed).normal())}


def toy_kill_always(config: dict, i: int, seed: int) -> dict:
    """Run ``config["victim"]`` SIGKILLs its worker every time (and counts its attempts)."""
    if i == config["victim"]:
        with open(config["marker"], "a") as fh:
            fh.write("x")
        os.kill(os.getpid(), signal.SIGKILL)
    return {"i": i, "x": float(run_rng(seed).normal())}


def _reference(tmp_path: Path, runs: int) -> list:
    ref = run_campaign("r", toy_kill_once, {"victim": -1, "marker": str(tmp_path / "none")},
                       runs, 7, tmp_path / "ref.db", CampaignOptions(backend="serial",
                                                                     progress=False))
    return ref.metrics


# ----------------------------------------------------------------------------- dead worker


@pytest.mark.parametrize("shared", [False, True], ids=["own-pool", "shared_executor"])
def test_a_worker_killed_once_is_replaced_and_its_runs_retried(tmp_path, shared):
    runs = 12
    cfg = {"victim": 3, "marker": str(tmp_path / "marker"), }
    # the reference must not share the victim's config (the hash would differ anyway)
    opts = CampaignOptions(workers=2, progress=False)
    if shared:
        with shared_executor(opts):
            res = run_campaign("k", toy_kill_once, cfg, runs, 7, tmp_path / "c.db", opts)
            again = run_campaign("k2", toy_kill_once, cfg, runs, 7, tmp_path / "c.db", opts)
        assert again.n_failed == 0  # the rebuilt shared pool serves the next campaign
    else:
        res = run_campaign("k", toy_kill_once, cfg, runs, 7, tmp_path / "c.db", opts)
    assert (tmp_path / "marker").exists()  # the worker really died
    assert res.n_failed == 0 and res.n_ok == runs
    ref = _reference(tmp_path, runs)
    assert [m["x"] for m in res.metrics] == [m["x"] for m in ref]  # row for row


def test_a_run_that_always_kills_its_worker_is_recorded_failed_after_bounded_retries(tmp_path):
    cfg = {"victim": 2, "marker": str(tmp_path / "attempts")}
    res = run_campaign("a", toy_kill_always, cfg, 8, 7, tmp_path / "c.db",
                       CampaignOptions(workers=2, progress=False))
    assert set(res.errors) == {2} and "worker process died" in res.errors[2]
    assert res.n_ok == 7
    attempts = len((tmp_path / "attempts").read_text())
    assert 1 + WORKER_RETRIES <= attempts <= 2 + WORKER_RETRIES


def test_a_callers_executor_that_breaks_raises_a_typed_error_naming_shared_executor(tmp_path):
    cfg = {"victim": 0, "marker": str(tmp_path / "marker")}
    with ProcessPoolExecutor(max_workers=1) as ex:
        with pytest.raises(BackendUnavailableError, match="shared_executor"):
            run_campaign("e", toy_kill_once, cfg, 4, 7, tmp_path / "c.db",
                         CampaignOptions(workers=1, progress=False), executor=ex)
    # a resume without executor= completes the campaign
    res = run_campaign("e", toy_kill_once, cfg, 4, 7, tmp_path / "c.db",
                       CampaignOptions(workers=1, progress=False, resume=True))
    assert res.n_ok == 4
