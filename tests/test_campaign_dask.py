"""The Dask distributed backend against a LocalCluster started by the test (issue 7)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import campaign_toys as toys
from hmas.campaign import CampaignOptions, run_campaign

distributed = pytest.importorskip(
    "distributed", reason="dask.distributed is not installed (pip install 'hmas[cluster]')")

TESTS = str(Path(__file__).resolve().parent)


@pytest.fixture(scope="module")
def dask_executor():
    # spawned worker processes must import campaign_toys by reference
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = TESTS + (os.pathsep + old if old else "")
    try:
        cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                           dashboard_address=None,
                                           scheduler_kwargs={"dashboard_address": ":0"})
    finally:
        if old is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = old
    client = distributed.Client(cluster)
    yield client.get_executor(pure=False)
    client.close()
    cluster.close()


DASK = CampaignOptions(backend="dask", progress=False)
SERIAL = CampaignOptions(backend="serial", progress=False)


def test_dask_matches_serial_bit_for_bit(tmp_path, dask_executor):
    ref = run_campaign("d", toys.toy_metrics, {"mu": 2.0}, 80, 9, tmp_path / "s.db", SERIAL)
    res = run_campaign("d", toys.toy_metrics, {"mu": 2.0}, 80, 9, tmp_path / "d.db", DASK,
                       executor=dask_executor)
    assert res.metrics == ref.metrics and res.n_failed == 0
    workers = set()
    import sqlite3

    with sqlite3.connect(tmp_path / "d.db") as con:
        workers = {w for (w,) in con.execute("SELECT DISTINCT worker FROM runs")}
    assert len(workers) >= 1 and all(":" in w for w in workers)


def test_dask_failing_run_recorded(tmp_path, dask_executor):
    res = run_campaign("f", toys.toy_fail, {"fail": [3]}, 10, 1, tmp_path / "f.db",
                       CampaignOptions(backend="dask", progress=False, chunk_size=4),
                       executor=dask_executor)
    assert list(res.errors) == [3] and res.n_ok == 9


def test_dask_resume(tmp_path, dask_executor):
    import sqlite3

    db = tmp_path / "r.db"
    full = run_campaign("r", toys.toy_metrics, {}, 30, 4, db, DASK, executor=dask_executor)
    with sqlite3.connect(db) as con:
        con.execute("DELETE FROM runs WHERE run_index % 3 = 0")
    again = run_campaign("r", toys.toy_metrics, {}, 30, 4, db,
                         CampaignOptions(backend="dask", resume=True, progress=False),
                         executor=dask_executor)
    assert again.computed == 10 and again.metrics == full.metrics


def test_dask_backend_starts_its_own_local_cluster(tmp_path, monkeypatch):
    monkeypatch.setenv("PYTHONPATH", TESTS + os.pathsep + os.environ.get("PYTHONPATH", ""))
    res = run_campaign("own", toys.toy_metrics, {}, 12, 2, tmp_path / "o.db",
                       CampaignOptions(backend="dask", workers=1, progress=False))
    ref = run_campaign("own", toys.toy_metrics, {}, 12, 2, tmp_path / "s.db", SERIAL)
    assert res.metrics == ref.metrics


def test_shared_executor_starts_one_cluster_for_many_campaigns(tmp_path, monkeypatch):
    import hmas.campaign.runner as runner
    from hmas.campaign import shared_executor

    monkeypatch.setenv("PYTHONPATH", TESTS + os.pathsep + os.environ.get("PYTHONPATH", ""))
    calls = []
    real = runner.make_executor

    def counting(options):
        calls.append(options.backend)
        return real(options)

    monkeypatch.setattr(runner, "make_executor", counting)
    opts = CampaignOptions(backend="dask", workers=1, progress=False)
    with shared_executor(opts):
        a = run_campaign("a", toys.toy_metrics, {}, 5, 1, tmp_path / "s.db", opts)
        b = run_campaign("b", toys.toy_fail, {"fail": [2]}, 5, 1, tmp_path / "s.db", opts)
    assert calls == ["dask"]
    assert a.n_ok == 5 and list(b.errors) == [2]
    with shared_executor(SERIAL):  # other backends: nothing shared, each campaign its own
        run_campaign("c", toys.toy_noop, {}, 2, 1, tmp_path / "s.db", SERIAL)
        run_campaign("d", toys.toy_noop, {}, 2, 1, tmp_path / "s.db", SERIAL)
    assert calls == ["dask", "serial", "serial"]


def test_unreachable_scheduler_fails_fast_before_any_experiment(tmp_path, monkeypatch, capsys):
    import hmas.campaign.runner as runner
    from hmas.cli import main

    monkeypatch.setattr(runner, "CONNECT_TIMEOUT_S", 1.0)
    out = tmp_path / "never"
    code = main(["reproduce", "localization", "--backend", "dask", "--address",
                 "tcp://127.0.0.1:9", "--out", str(out), "--no-progress"])
    assert code == 2
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in capsys.readouterr().err
    assert not out.exists()
