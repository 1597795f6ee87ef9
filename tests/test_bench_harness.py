"""The ``hmas bench`` harness: extra values, close hooks, skips, errors; campaign benchmarks."""

from __future__ import annotations

import json
import os

import pytest

from hmas.bench import harness
from hmas.bench.harness import Benchmark, SkipBenchmark, format_table, run_benchmarks


@pytest.fixture()
def fake_benchmarks():
    closed = []

    def setup_extra(quick):
        def fn():
            return {"value": 2.5, "peak_mb": 10.0}

        fn.close = lambda: closed.append("extra")
        return fn

    def setup_skip(quick):
        raise SkipBenchmark("needs a unicorn")

    def setup_error(quick):
        def fn():
            raise RuntimeError("broken benchmark")

        fn.close = lambda: closed.append("error")
        return fn

    names = {"t_extra": setup_extra, "t_skip": setup_skip, "t_error": setup_error}
    for n, s in names.items():
        harness.register_benchmark(Benchmark(n, s, unit="x", target=3.0, warmup=0))
    yield closed
    for n in names:
        harness._BENCH.pop(n, None)


def test_extra_values_close_hooks_skips_and_errors(fake_benchmarks):
    rep = run_benchmarks(only=["t_extra", "t_skip", "t_error"], quick=True)
    by = {r["name"]: r for r in rep["benchmarks"]}
    assert by["t_extra"]["median"] == 2.5 and by["t_extra"]["extra"] == {"peak_mb": 10.0}
    assert by["t_extra"]["meets_target"] is True
    assert by["t_skip"]["skipped"] == "needs a unicorn" and "error" not in by["t_skip"]
    assert "RuntimeError: broken benchmark" in by["t_error"]["error"]
    assert sorted(fake_benchmarks) == ["error", "extra"]  # closed even after an error
    table = format_table(rep)
    assert "peak_mb=10" in table and "skipped: needs a unicorn" in table and "ERROR" in table


def test_campaign_benchmarks_are_registered_and_run_quick():
    rep = run_benchmarks(only=["campaign_overhead_pool"], quick=True)
    r = rep["benchmarks"][0]
    assert "error" not in r, r
    assert r["unit"] == "ms/run" and r["target"] == 5.0 and r["extra"]["runs"] == 1000
    names = set(harness._BENCH)
    assert {"campaign_overhead_pool", "campaign_overhead_dask", "campaign_speedup_2w",
            "campaign_10k_pool", "campaign_10k_dask"} <= names


def test_unknown_benchmark_is_an_error():
    from hmas.errors import InvalidConfigError

    with pytest.raises(InvalidConfigError, match="accepted"):
        run_benchmarks(only=["no_such_bench"], quick=True)


@pytest.mark.parametrize("kw", [{"name": ""}, {"repeat": 0}, {"quick_repeat": 0},
                                {"warmup": -1}, {"target": float("nan")}, {"setup": 3}])
def test_benchmark_definitions_are_validated(kw):
    # bad definitions were accepted (a zero repeat count was silently raised to 1)
    from hmas.errors import InvalidConfigError

    args = {"name": "b", "setup": lambda quick: (lambda: None), **kw}
    with pytest.raises(InvalidConfigError):
        Benchmark(**args)


def test_memory_is_recorded_per_row_and_outside_the_timed_calls():
    """peak_mem_mb sees a 40 MB NumPy array made by the call (tracemalloc, in one extra call
    after the timed ones); the RSS growth sees it too; trace_memory=False skips the extra call."""
    import numpy as np

    calls = []

    def setup(quick):
        def fn():
            import tracemalloc

            calls.append(tracemalloc.is_tracing())
            a = np.ones(5_000_000)  # 40 MB, touched so that it is resident
            return float(a.sum() * 0.0 + 1.0)
        return fn

    harness.register_benchmark(Benchmark("t_mem", setup, unit="x", repeat=2, quick_repeat=2,
                                         warmup=0))
    harness.register_benchmark(Benchmark("t_nomem", setup, unit="x", repeat=2, quick_repeat=2,
                                         warmup=0, trace_memory=False))
    try:
        rep = run_benchmarks(only=["t_mem", "t_nomem"], quick=True)
    finally:
        harness._BENCH.pop("t_mem", None)
        harness._BENCH.pop("t_nomem", None)
    by = {r["name"]: r for r in rep["benchmarks"]}
    assert calls == [False, False, True, False, False]  # traced call last, timed ones untraced
    assert 39.0 < by["t_mem"]["peak_mem_mb"] < 60.0
    assert by["t_nomem"]["peak_mem_mb"] is None
    if by["t_mem"]["rss_peak_reset"]:  # Linux with clear_refs: the growth is this call's
        assert 35.0 < by["t_mem"]["rss_growth_mb"] < 200.0
    assert "pyMB" in format_table(rep) and rep["date_utc"]


def test_target_ratio_is_checked_and_validated():
    from hmas.errors import InvalidConfigError

    with pytest.raises(InvalidConfigError, match="baseline"):
        Benchmark("b", lambda q: (lambda: None), target_ratio=2.0)
    harness.register_benchmark(Benchmark("t_base", lambda q: (lambda: 8.0), unit="s",
                                         warmup=0, trace_memory=False))
    harness.register_benchmark(Benchmark("t_fast", lambda q: (lambda: 2.0), unit="s",
                                         baseline="t_base", target=1.0, target_ratio=3.0,
                                         warmup=0, trace_memory=False))
    try:
        rep = run_benchmarks(only=["t_fast"], quick=True)
    finally:
        harness._BENCH.pop("t_base", None)
        harness._BENCH.pop("t_fast", None)
    r = {r["name"]: r for r in rep["benchmarks"]}["t_fast"]
    assert r["ratio"] == 4.0 and r["meets_target_ratio"] is True and r["meets_target"] is False


def test_reproduce_rows_are_long_rows_and_read_the_wall_times(tmp_path):
    import json

    from hmas.bench import bench_reproduce

    for name in ("reproduce_quick_all", "reproduce_all"):
        r = run_benchmarks(only=[name], quick=True)["benchmarks"][0]
        assert "skipped" in r and "full set" in r["skipped"]
    (tmp_path / "formation").mkdir()
    (tmp_path / "formation" / "meta.json").write_text(json.dumps({"wall_time_s": 12.5}))
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "meta.json").write_text("{not json")
    assert bench_reproduce.reproduce_wall_times(tmp_path) == {"formation": 12.5}


@pytest.mark.slow
def test_reproduce_row_runs_one_quick_experiment():
    from hmas.bench import bench_reproduce

    job = bench_reproduce._Reproduce(True, ("localization",))
    try:
        out = job()
    finally:
        job.close()
    assert out["exit_code"] == 0 and out["value"] > out["wall_localization_s"] > 0


def test_blas_threads_option_pins_and_restores():
    from hmas.campaign.blas import _openblas_pools
    from hmas.errors import InvalidConfigError

    seen = []

    def setup(quick):
        return lambda: seen.append([int(g()) for _, _, g in _openblas_pools()]) or 1.0

    harness.register_benchmark(Benchmark("t_blas", setup, unit="x", warmup=0,
                                         trace_memory=False))
    before = {p: int(g()) for p, _, g in _openblas_pools()}
    try:
        rep = run_benchmarks(only=["t_blas"], quick=True, blas_threads=1)
        with pytest.raises(InvalidConfigError, match="blas_threads"):
            run_benchmarks(only=["t_blas"], quick=True, blas_threads=0)
    finally:
        harness._BENCH.pop("t_blas", None)
    assert rep["blas_threads"] == 1 and all(set(s) <= {1} for s in seen)
    after = {p: int(g()) for p, _, g in _openblas_pools()}
    assert {p: after[p] for p in before} == before  # the pools there before: restored
    # a BLAS first loaded inside the run (CasADi's, SciPy's) is left at OpenBLAS's default
    if "OPENBLAS_NUM_THREADS" not in os.environ:
        assert all(after[p] == (os.cpu_count() or 1) for p in set(after) - set(before))


def test_rows_are_reported_as_they_finish_and_the_json_is_replaced_only_when_complete(
        fake_benchmarks, tmp_path, monkeypatch, capsys):
    from hmas.cli import main

    seen = []
    rep = run_benchmarks(only=["t_extra", "t_skip", "t_error"], quick=True,
                         on_row=lambda r: seen.append(r))
    assert [len(r["benchmarks"]) for r in seen] == [1, 2, 3]
    assert not any(r["complete"] for r in seen) and rep["complete"] is True
    assert seen[0]["benchmarks"][0]["median"] == 2.5

    out = tmp_path / "b.json"
    assert main(["bench", "--only", "t_extra", "--quick", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["complete"] is True
    assert not (tmp_path / "b.json.partial").exists()

    # a crash (here Ctrl-C) in a later row: the finished rows are in b.json.partial and the
    # complete report of the previous run at b.json is untouched
    before = out.read_text()
    real = harness._measure

    def measure(b, quick):
        if b.name == "t_skip":
            raise KeyboardInterrupt
        return real(b, quick)

    monkeypatch.setattr(harness, "_measure", measure)
    assert main(["bench", "--only", "t_extra", "t_skip", "--quick", "--json", str(out)]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert out.read_text() == before
    part = json.loads((tmp_path / "b.json.partial").read_text())
    assert part["complete"] is False and [r["name"] for r in part["benchmarks"]] == ["t_extra"]
