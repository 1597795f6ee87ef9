"""Campaign runner and store: determinism, failures, crashes, resume, bounded memory."""

from __future__ import annotations

import io
import os
import sqlite3
from concurrent.futures import Executor, Future, ThreadPoolExecutor

import numpy as np
import pytest

import campaign_toys as toys
from hmas.campaign import (
    CampaignOptions,
    Progress,
    ResultStore,
    derive_seed,
    record_campaigns,
    run_campaign,
)
from hmas.errors import InvalidConfigError

SERIAL = CampaignOptions(backend="serial", progress=False)
POOL2 = CampaignOptions(backend="process", workers=2, progress=False)


def _metrics(res):
    return [None if m is None else (m["i"], m["x"], tuple(m["v"])) for m in res.metrics]


def test_seeds_come_from_seedsequence_and_are_distinct():
    s = [derive_seed(7, i) for i in range(200)]
    assert len(set(s)) == 200
    assert derive_seed(7, 3) == derive_seed(7, 3)
    assert derive_seed(7, 3, stream=1) != derive_seed(7, 3, stream=0)
    expect = int(np.random.SeedSequence(7, spawn_key=(0, 3)).generate_state(1, np.uint64)[0])
    assert derive_seed(7, 3) == expect


def test_same_seed_same_metrics_across_executors_and_chunk_sizes(tmp_path):
    ref = run_campaign("c", toys.toy_metrics, {"mu": 1.0}, 60, 11, tmp_path / "a.db", SERIAL)
    assert ref.n_ok == 60 and ref.n_failed == 0
    for k, opts in enumerate((
        POOL2,
        CampaignOptions(backend="process", workers=2, progress=False, chunk_size=1),
        CampaignOptions(backend="process", workers=1, progress=False, chunk_size=7),
    )):
        res = run_campaign("c", toys.toy_metrics, {"mu": 1.0}, 60, 11, tmp_path / f"{k}.db", opts)
        assert _metrics(res) == _metrics(ref)  # bit for bit, whatever the chunking
        assert res.seeds == ref.seeds
    # any single run can be recomputed alone from its seed
    assert toys.toy_metrics({"mu": 1.0}, 17, ref.seeds[17]) == ref.metrics[17]
    other = run_campaign("c", toys.toy_metrics, {"mu": 1.0}, 60, 12, tmp_path / "b.db", SERIAL)
    assert other.column("x").tolist() != ref.column("x").tolist()


def test_failing_run_is_recorded_and_the_rest_complete(tmp_path):
    db = tmp_path / "f.db"
    res = run_campaign("f", toys.toy_fail, {"fail": [2, 5]}, 12, 1, db, POOL2)
    assert sorted(res.errors) == [2, 5]
    assert res.n_failed == 2 and res.n_ok == 10
    assert res.metrics[2] is None and res.metrics[3] is not None
    assert "ValueError: toy failure of run 2" in res.errors[2]
    with ResultStore(db) as st:
        rows = {r["run_index"]: r for r in st.rows("f", res.config_hash)}
    assert rows[5]["status"] == "error" and "Traceback" in rows[5]["traceback"]
    assert "toy_fail" in rows[5]["traceback"]
    assert len(res.column("x")) == 10


def test_a_run_that_kills_its_worker_is_isolated(tmp_path):
    res = run_campaign("k", toys.toy_crash, {"crash": 7}, 30, 3, tmp_path / "k.db", POOL2)
    assert list(res.errors) == [7]
    assert "worker process died" in res.errors[7]
    assert res.n_ok == 29
    ref = run_campaign("k", toys.toy_metrics, {"crash": 7}, 30, 3, tmp_path / "r.db", SERIAL)
    assert [m for i, m in enumerate(res.metrics) if i != 7] == \
        [m for i, m in enumerate(ref.metrics) if i != 7]


def test_resume_computes_only_missing_runs_and_equals_uninterrupted(tmp_path):
    db = tmp_path / "r.db"
    full = run_campaign("r", toys.toy_metrics, {}, 40, 5, tmp_path / "full.db", SERIAL)
    first = run_campaign("r", toys.toy_metrics, {}, 40, 5, db, SERIAL)
    with sqlite3.connect(db) as con:  # simulate an interruption after 13 stored runs
        con.execute("DELETE FROM runs WHERE run_index >= 13")
    again = run_campaign("r", toys.toy_metrics, {}, 40, 5, db,
                         CampaignOptions(backend="process", workers=2, resume=True,
                                         progress=False))
    assert again.computed == 27
    assert _metrics(again) == _metrics(full) == _metrics(first)
    nothing = run_campaign("r", toys.toy_metrics, {}, 40, 5, db,
                           CampaignOptions(backend="serial", resume=True, progress=False))
    assert nothing.computed == 0 and _metrics(nothing) == _metrics(full)
    # without resume, the stored runs of this campaign are recomputed
    fresh = run_campaign("r", toys.toy_metrics, {}, 40, 5, db, SERIAL)
    assert fresh.computed == 40 and _metrics(fresh) == _metrics(full)
    # a larger N reuses the first runs
    more = run_campaign("r", toys.toy_metrics, {}, 50, 5, db,
                        CampaignOptions(backend="serial", resume=True, progress=False))
    assert more.computed == 10 and _metrics(more)[:40] == _metrics(full)


class _CountingExecutor(Executor):
    """Thread pool that records how many tasks were in flight at most."""

    def __init__(self) -> None:
        self.inner = ThreadPoolExecutor(2)
        self.inflight = 0
        self.max_inflight = 0
        self.submitted = 0

    def submit(self, fn, /, *args, **kwargs) -> Future:
        self.inflight += 1
        self.submitted += 1
        self.max_inflight = max(self.max_inflight, self.inflight)
        f = self.inner.submit(fn, *args, **kwargs)

        def _done(_f):
            self.inflight -= 1

        f.add_done_callback(_done)
        return f


def test_bounded_window_and_chunking(tmp_path):
    ex = _CountingExecutor()
    opts = CampaignOptions(workers=2, progress=False)
    res = run_campaign("w", toys.toy_noop, {}, 3000, 1, tmp_path / "w.db", opts, executor=ex)
    ex.inner.shutdown()
    assert res.n_ok == 3000 and [m["i"] for m in res.metrics] == list(range(3000))
    assert ex.max_inflight <= 4  # 2 x workers chunks, never one future per run
    assert ex.submitted < 3000 / 5  # short runs were batched into chunks


def test_large_arrays_are_files_next_to_the_db(tmp_path):
    db = tmp_path / "a.db"
    res = run_campaign("arr/x", toys.toy_arrays, {}, 6, 2, db, POOL2)
    a = res.load_arrays(4)
    rng = np.random.default_rng(res.seeds[4])
    np.testing.assert_array_equal(a["traj"], rng.normal(size=(10, 3)))
    assert res.metrics[4]["last"] == a["traj"][-1, 0]
    files = sorted(p.name for p in (tmp_path / "a_arrays").rglob("*") if p.is_file())
    assert files == [f"run_{i:06d}.npz" for i in range(6)]  # no temporary files left
    with pytest.raises(KeyError):
        run_campaign("m", toys.toy_metrics, {}, 2, 2, db, SERIAL).load_arrays(0)


def test_run_function_must_be_picklable_for_processes(tmp_path):
    with pytest.raises(InvalidConfigError, match="module level"):
        run_campaign("l", lambda c, i, s: {}, {}, 2, 0, tmp_path / "l.db", POOL2)
    ok = run_campaign("l", lambda c, i, s: {"i": i}, {}, 2, 0, tmp_path / "l.db", SERIAL)
    assert ok.n_ok == 2


def test_bad_results_are_recorded_errors(tmp_path):
    res = run_campaign("n", toys.toy_bad_return, {}, 2, 0, tmp_path / "n.db", POOL2)
    assert res.n_failed == 2
    assert "must return a dict" in res.errors[0]
    assert "TypeError" in res.errors[1] and "serializable" in res.errors[1]


@pytest.mark.parametrize("kw, word", [
    ({"backend": "spark"}, "accepted: process, serial, dask"),
    ({"workers": 0}, "workers"),
    ({"chunk_size": 0}, "chunk_size"),
    ({"address": "tcp://h:1"}, "dask"),
])
def test_options_are_validated(kw, word):
    with pytest.raises(InvalidConfigError, match=word):
        CampaignOptions(**kw)


def test_runs_seed_and_fn_validated(tmp_path):
    with pytest.raises(InvalidConfigError, match="runs"):
        run_campaign("x", toys.toy_noop, {}, -1, 0, tmp_path / "x.db", SERIAL)
    with pytest.raises(InvalidConfigError, match="seed"):
        run_campaign("x", toys.toy_noop, {}, 1, -3, tmp_path / "x.db", SERIAL)
    with pytest.raises(InvalidConfigError, match="callable"):
        run_campaign("x", None, {}, 1, 0, tmp_path / "x.db", SERIAL)


def test_partial_run_functions_resume(tmp_path):
    import functools

    fn = functools.partial(toys.toy_fail, {"fail": []})
    wrap = functools.partial(_call_with_config, fn)
    a = run_campaign("p", wrap, {}, 4, 0, tmp_path / "p.db", POOL2)
    b = run_campaign("p", wrap, {}, 4, 0, tmp_path / "p.db",
                     CampaignOptions(backend="serial", resume=True, progress=False))
    assert b.computed == 0 and b.metrics == a.metrics and a.n_ok == 4


def _call_with_config(inner, config, i, seed):
    return inner(i, seed)


def test_record_campaigns_logs_failures(tmp_path):
    with record_campaigns() as log:
        run_campaign("a", toys.toy_fail, {"fail": [0]}, 3, 0, tmp_path / "x.db", SERIAL)
        run_campaign("b", toys.toy_noop, {}, 2, 0, tmp_path / "x.db", SERIAL)
    assert [(c["name"], c["runs"], c["failed"]) for c in log] == [("a", 3, 1), ("b", 2, 0)]
    assert all(c["wall_time_s"] >= 0 and c["config_hash"] for c in log)


def test_progress_plain_lines_and_summary():
    buf = io.StringIO()
    p = Progress("demo", total=10, already=2, stream=buf, interval=0.0)
    p.update(ok=3)
    p.update(failed=1)
    p.close()
    text = buf.getvalue()
    assert "[demo] 5/10 runs, 2 resumed" in text
    assert "6/10 runs, 1 failed" in text
    assert "done: 4 runs computed, 1 failed (2 resumed from the store)" in text
    assert "\r" not in text


class _FakeTTY(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_on_a_tty():
    buf = _FakeTTY()
    p = Progress("bar", total=4, stream=buf, tty_interval=0.0)
    p.update(ok=2)
    p.close()
    text = buf.getvalue()
    assert "\r" in text and "#" in text and "eta" in text and " 50.0%" in text


def test_quiet_progress_prints_nothing(tmp_path, capsys):
    run_campaign("q", toys.toy_noop, {}, 3, 0, tmp_path / "q.db", SERIAL)
    assert capsys.readouterr().err == ""


def test_store_opens_a_database_without_the_arrays_column(tmp_path):
    db = tmp_path / "old.db"
    with sqlite3.connect(db) as con:
        con.executescript(
            "CREATE TABLE runs (campaign TEXT NOT NULL, run_index INTEGER NOT NULL, "
            "config_hash TEXT NOT NULL, seed TEXT NOT NULL, status TEXT NOT NULL, metrics TEXT, "
            "error TEXT, traceback TEXT, started REAL, finished REAL, duration_s REAL, "
            "worker TEXT, PRIMARY KEY (campaign, config_hash, run_index));")
    res = run_campaign("o", toys.toy_noop, {}, 3, 0, db, SERIAL)
    assert res.n_ok == 3
    with ResultStore(db) as st:
        assert st.counts("o", res.config_hash) == {"ok": 3}
        assert st.campaigns()[0]["runs"] == 3


def test_resume_keeps_failed_runs_unless_asked_to_retry(tmp_path):
    db = tmp_path / "rf.db"
    first = run_campaign("rf", toys.toy_fail, {"fail": [1, 4]}, 6, 0, db, SERIAL)
    assert sorted(first.errors) == [1, 4]
    kept = run_campaign("rf", toys.toy_fail, {"fail": [1, 4]}, 6, 0, db,
                        CampaignOptions(backend="serial", resume=True, progress=False))
    assert kept.computed == 0 and sorted(kept.errors) == [1, 4]
    retried = run_campaign("rf", toys.toy_fail, {"fail": [1, 4]}, 6, 0, db,
                           CampaignOptions(backend="serial", resume=True, retry_failed=True,
                                           progress=False))
    assert retried.computed == 2 and sorted(retried.errors) == [1, 4]


@pytest.mark.slow
def test_ten_thousand_short_runs_complete_in_bounded_memory(tmp_path):
    # issue 7: "a campaign of 10 000 short runs completes ... memory bounded"; the bound is
    # generous (the read-back of 10 000 small dicts is a few MB) and catches per-run leaks
    # such as keeping every future
    from hmas.bench.bench_campaign import rss_mb

    before = rss_mb()
    res = run_campaign("big", toys.toy_noop, {}, 10_000, 1, tmp_path / "big.db", POOL2)
    assert res.n_ok == 10_000 and [m["i"] for m in res.metrics[::997]] == list(range(0, 10_000,
                                                                                        997))
    assert rss_mb("VmHWM") - before < 200


def test_bad_store_paths_and_configs_raise_typed_errors(tmp_path):
    # these used to escape as sqlite3.OperationalError / DatabaseError, TypeError, ValueError
    with pytest.raises(InvalidConfigError, match="is a directory"):
        run_campaign("c", toys.toy_metrics, {"mu": 1.0}, 2, 1, tmp_path, SERIAL)
    junk = tmp_path / "junk.db"
    junk.write_bytes(b"not a database " * 20)
    with pytest.raises(InvalidConfigError, match="cannot use .* as a campaign store"):
        run_campaign("c", toys.toy_metrics, {"mu": 1.0}, 2, 1, junk, SERIAL)
    with pytest.raises(InvalidConfigError, match="JSON-serialisable"):
        run_campaign("c", toys.toy_metrics, {"mu": object()}, 2, 1, tmp_path / "a.db", SERIAL)
    with pytest.raises(InvalidConfigError, match="campaign_seed must be an integer >= 0"):
        derive_seed(-1, 0)
    with pytest.raises(InvalidConfigError, match="run_index"):
        derive_seed(1, 1.5)


def test_a_store_that_cannot_open_fails_typed_and_leaves_no_worker_process(tmp_path):
    # a fresh process-pool campaign starts its workers and first chunks before it opens the
    # store: a store that cannot be used still raises the typed error, and the pool is gone
    import multiprocessing

    junk = tmp_path / "junk.db"
    junk.write_bytes(b"not a database " * 20)
    with pytest.raises(InvalidConfigError, match="cannot use .* as a campaign store"):
        run_campaign("c", toys.toy_metrics, {"mu": 1.0}, 6, 1, junk, POOL2)
    with pytest.raises(InvalidConfigError, match="is a directory"):
        run_campaign("c", toys.toy_metrics, {"mu": 1.0}, 6, 1, tmp_path, POOL2)
    assert multiprocessing.active_children() == []
    assert junk.read_bytes() == b"not a database " * 20  # nothing was written into it


def test_a_chunk_is_stored_in_one_transaction_and_keeps_the_rows_before_a_failing_one(
        tmp_path):
    from hmas.campaign import StoreError

    with ResultStore(tmp_path / "s.db") as st:
        st.register_campaign("c", "h", {}, 1, 4)
        rows = [(i, 10 + i, "ok", {"i": i}, None, None, 0.0, 1.0, "w", None) for i in range(2)]
        bad = (2, 12, None, {"i": 2}, None, None, 0.0, 1.0, "w", None)  # status NOT NULL
        with pytest.raises(StoreError, match="store runs 0-3"):
            st.write_many("c", "h", rows + [bad, (3, 13, "ok", {"i": 3}, None, None, 0.0, 1.0,
                                                  "w", None)])
        got = st.rows("c", "h")
        assert [(r["run_index"], r["seed"], r["metrics"]) for r in got] == [
            (0, 10, {"i": 0}), (1, 11, {"i": 1})]
        st.write_many("c", "h", [(2, 12, "error", None, "E: x", "tb", 0.0, 1.0, "w", None)])
        assert st.counts("c", "h") == {"ok": 2, "error": 1}


def _child_rediscoveries(queue) -> None:
    import numpy

    from hmas.campaign import blas

    calls: list[int] = []
    found = blas._openblas_pools
    blas._openblas_pools = lambda: calls.append(1) or found()
    threads = len(os.listdir("/proc/self/task"))
    blas.limit_blas_threads(1)
    counts = [int(get()) for _, _, get in found()]
    a = numpy.arange(9.0).reshape(3, 3)
    queue.put((len(calls), threads, len(os.listdir("/proc/self/task")), counts,
               (a @ a).tolist()))


def test_blas_pools_are_found_once_in_the_driver_and_reused_by_forked_workers(monkeypatch):
    """Issue 18: the driver finds the BLAS pools before it forks (prepare_blas_pinning), a
    forked worker pins them without looking again; a library loaded later is looked for."""
    import ctypes
    import multiprocessing
    import sysconfig
    from pathlib import Path

    import numpy  # noqa: F401 - the OpenBLAS libraries are mapped

    from hmas.campaign import blas

    blas.prepare_blas_pinning()
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_child_rediscoveries, args=(queue,))
    child.start()
    calls, threads_before, threads_after, counts, product = queue.get(timeout=60)
    assert calls == 0  # the worker used what the driver found
    # and it started no thread: OpenBLAS's setter restarts the pool a fork took down (one
    # spinning thread per library and extra core) before it stores the count
    assert threads_after == threads_before and counts and set(counts) == {1}
    a = np.arange(9.0).reshape(3, 3)
    assert product == (a @ a).tolist()
    child.join(60)
    assert child.exitcode == 0

    controller, pools = blas._found_pools()
    calls: list[int] = []
    monkeypatch.setattr(blas, "_openblas_pools", lambda: calls.append(1) or pools)
    assert blas._found_pools()[0] is controller and calls == []  # cached
    mapped = Path("/proc/self/maps").read_text()
    spare = [p for p in sorted(Path(sysconfig.get_config_var("DESTSHARED")).glob("*.so"))
             if str(p) not in mapped]
    if not spare:
        pytest.skip("no unloaded extension library to load")
    ctypes.CDLL(str(spare[0]))  # a new shared object: the cache no longer applies
    assert blas._found_pools()[0] is not controller and calls == [1]


def test_local_worker_count_is_bounded_and_retry_needs_resume():
    # workers=99999 used to start forking a process pool of that size on this machine
    from hmas.campaign import max_local_workers

    with pytest.raises(InvalidConfigError, match="too many"):
        CampaignOptions(workers=max_local_workers() + 1)
    with pytest.raises(InvalidConfigError, match="too many"):
        CampaignOptions(backend="dask", workers=max_local_workers() + 1)
    # a remote Dask scheduler: workers only sizes the chunks in flight, no local processes
    assert CampaignOptions(backend="dask", address="tcp://h:8786",
                           workers=max_local_workers() + 1).workers == max_local_workers() + 1
    assert CampaignOptions(workers=max_local_workers()).workers == max_local_workers()
    with pytest.raises(InvalidConfigError, match="needs resume"):
        CampaignOptions(retry_failed=True)


def test_workers_pin_blas_and_unpickle_the_config_once(tmp_path):
    """Issue 18: every pool worker runs BLAS on one thread and unpickles (fn, config) once,
    however many chunks it runs; the driver's own BLAS pool is left alone."""
    import numpy  # noqa: F401 - the OpenBLAS libraries are mapped

    from hmas.campaign import CampaignOptions, run_campaign

    cfg = toys.CountedUnpickle(big=list(range(1000)))
    env_before = os.environ.get("OPENBLAS_NUM_THREADS")
    res = run_campaign("facts", toys.toy_worker_facts, cfg, 12, 0, tmp_path / "f.db",
                       CampaignOptions(backend="process", workers=2, chunk_size=1,
                                       progress=False))
    rows = res.ok()
    assert len(rows) == 12
    assert all(r["loads"] == 1 for r in rows), [r["loads"] for r in rows]
    assert all(r["env"] == "1" for r in rows)
    assert all(r["blas_threads"] and set(r["blas_threads"]) == {1} for r in rows), rows
    assert os.getpid() not in {r["pid"] for r in rows}
    assert os.environ.get("OPENBLAS_NUM_THREADS") == env_before
