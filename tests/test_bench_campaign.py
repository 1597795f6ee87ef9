"""The campaign speed-up row's diagnostics: the best split of indivisible runs over workers of
different speeds, and the per-worker statistics read from a campaign's store."""

from __future__ import annotations

import pytest

from hmas.bench.bench_campaign import _split_stats, best_split_makespan, cpu_run, pool_control
from hmas.campaign import CampaignOptions, run_campaign
from hmas.errors import HmasError


def test_best_split_of_equal_runs_on_equal_and_unequal_workers():
    # equal workers: an even count splits evenly, an odd count leaves one run over
    assert best_split_makespan(24, [0.07, 0.07]) == pytest.approx(12 * 0.07)
    assert best_split_makespan(25, [0.07, 0.07]) == pytest.approx(13 * 0.07)
    # 70 and 75 ms: 12 + 12 runs (900 ms) beats 13 + 11 (910 ms), the divisible 869 ms is
    # out of reach
    assert best_split_makespan(24, [0.070, 0.075]) == pytest.approx(0.900)
    # a worker twice as slow takes a third of the runs
    assert best_split_makespan(24, [0.05, 0.10]) == pytest.approx(0.80)
    assert best_split_makespan(0, [0.05, 0.10]) == 0.0
    assert best_split_makespan(5, [0.3]) == pytest.approx(1.5)


def test_best_split_is_the_brute_force_optimum_for_two_workers():
    for runs in (1, 7, 24, 31):
        for a, b in ((0.07, 0.0733), (0.064, 0.0761), (0.07, 0.127)):
            brute = min(max(k * a, (runs - k) * b) for k in range(runs + 1))
            assert best_split_makespan(runs, [a, b]) == pytest.approx(brute)


@pytest.mark.parametrize("runs, times", [(4, []), (4, [0.1, 0.0]), (4, [-1.0]), (-1, [0.1]),
                                         (2.5, [0.1]), (True, [0.1])])
def test_best_split_refuses_bad_input(runs, times):
    with pytest.raises(HmasError):
        best_split_makespan(runs, times)


def test_split_stats_read_each_workers_runs_from_the_store(tmp_path):
    opts = CampaignOptions(backend="process", workers=2, progress=False, chunk_size=1)
    res = run_campaign("s", cpu_run, {"n": 20_000}, 6, 0, tmp_path / "s.db", opts)
    out = _split_stats(res, res.wall_time_s)
    assert sum(out["worker_runs"]) == 6
    assert all(m > 0 for m in out["worker_run_mean_s"])
    assert 0 < out["busy_fraction_2w"] <= 1
    if len(out["worker_runs"]) == 2:  # one worker may have taken every run
        assert out["busy_fraction_2w"] <= out["split_bound_2w"] * (1 + 1e-9)
    assert pool_control(20_000, 4, 2) > 0


def test_the_text_table_rounds_floats_inside_lists_and_dicts():
    from hmas.bench.harness import _fmt_extra

    assert _fmt_extra(1.23456789) == "1.235"
    assert _fmt_extra([0.123456, 2]) == "[0.1235, 2]"
    assert _fmt_extra({"value": [1.9876543, 2.0], "n": 3}) == "{value: [1.988, 2], n: 3}"
    assert _fmt_extra("acados") == "acados"
