"""hmas.campaign.stats (metric columns, the delta-method ratio SE) and hmas.campaign.batching."""

import math

import numpy as np
import pytest

from hmas.campaign import CampaignOptions
from hmas.campaign.batching import BATCH_MAX, batched_options
from hmas.campaign.stats import as_floats, column, finite_stat, is_finite, is_real, ratio_se
from hmas.errors import InvalidInputError


def test_columns_turn_missing_values_into_nan_and_stats_skip_them():
    runs = [{"t_s": 2.0, "E": 1}, {"t_s": None, "E": 3}, {"E": 5}, {"t_s": 4.0, "E": 7}]
    t = column(runs, "t_s")
    assert t.shape == (4,) and np.isnan(t[1]) and np.isnan(t[2])
    assert finite_stat(np.nanmean, t) == 3.0 and finite_stat(np.nanmedian, column(runs, "E")) == 4
    assert finite_stat(np.nanmean, column(runs[1:3], "t_s")) is None
    assert as_floats([1, None, 2.5]).tolist()[::2] == [1.0, 2.5]
    assert is_real(np.float32(1)) and not is_real(True) and not is_finite(math.inf)


def test_ratio_se_is_the_ratio_of_means_over_finite_pairs():
    r, se = ratio_se([2.0, None, 4.0, 6.0, math.nan], [1.0, 5.0, 2.0, 2.0, 1.0])
    assert r == pytest.approx(12.0 / 5.0)  # pairs 0, 2, 3 only
    a, b = np.array([2.0, 4.0, 6.0]), np.array([1.0, 2.0, 2.0])
    # delta method written out by hand for these three pairs
    ma, mb, C = a.mean(), b.mean(), np.cov(a, b)
    want = math.sqrt((ma / mb) ** 2 * (C[0, 0] / ma**2 + C[1, 1] / mb**2
                                       - 2 * C[0, 1] / (ma * mb)) / 3)
    assert se == pytest.approx(want, rel=1e-12)
    assert ratio_se([1.0, None], [1.0, 2.0]) == (None, None)


def test_ratio_se_matches_the_spread_of_the_ratio_over_repeated_experiments():
    """The SE predicts the standard deviation of the ratio of means over many independent
    experiments of n correlated pairs (true ratio 2)."""
    rng = np.random.default_rng(4)
    n, reps = 200, 1500
    ratios, ses = [], []
    for _ in range(reps):
        z = rng.normal(size=n)
        b = 5.0 + z + 0.5 * rng.normal(size=n)
        a = 10.0 + 1.5 * z + 1.0 * rng.normal(size=n)
        r, s = ratio_se(a, b)
        ratios.append(r)
        ses.append(s)
    assert np.mean(ratios) == pytest.approx(2.0, abs=0.01)
    assert np.median(ses) == pytest.approx(np.std(ratios, ddof=1), rel=0.1)


def test_batched_options_size_one_chunk_per_worker_unless_fixed():
    opts = batched_options(CampaignOptions(workers=2), 100)
    assert opts.chunk_size == min(BATCH_MAX, 50) and opts.workers == 2
    assert batched_options(CampaignOptions(workers=4), 10).chunk_size == 3
    assert batched_options(CampaignOptions(workers=1), 1000, max_chunk=16).chunk_size == 16
    fixed = CampaignOptions(workers=2, chunk_size=7)
    assert batched_options(fixed, 100) is fixed
    for bad in (0, 2.5, True):
        with pytest.raises(InvalidInputError, match="runs"):
            batched_options(None, bad)
    with pytest.raises(InvalidInputError, match="max_chunk"):
        batched_options(None, 10, max_chunk=0)
