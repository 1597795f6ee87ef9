"""Golden regression of the ``formation`` experiment (issue 12: behaviour kept).

``tests/golden/formation_reproduce_quick.json`` is the ``results.json`` of
``hmas reproduce formation --quick --seed 7`` taken before the closed loop moved onto the
engine (:mod:`hmas.sim`). The fast test reruns, in-process, every per-run metric of the batches
whose statistics the report uses (MA, and SA at each test's final tuned gain: 8 seeds each)
and compares them with the stored per-run lists and means. The arithmetic of a run is
unchanged by the move (same RNG draws in the same order, same float operations, energies
summed sequentially), so every number must be **bit-identical**: no tolerance.

The slow test reruns the whole quick experiment (tuning included) and compares the tuning
histories and all statistics, again bit for bit.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hmas.campaign import derive_seed

GOLDEN = json.loads((Path(__file__).parent / "golden" / "formation_reproduce_quick.json")
                    .read_text())
SEED = GOLDEN["seed"]
RUNS = GOLDEN["runs"]
# per-run lists stored by the aggregation, and the metric of run_one they come from
LISTS = {"t_s": "t_s", "E_s": "E_s", "E2_s": "E2_s", "t_s_uav_all": "t_s_uav",
         "t_s_ugv_all": "t_s_ugv", "E_s_uav_all": "E_s_uav", "E_s_ugv_all": "E_s_ugv"}
# statistics that depend on nothing machine-specific (wall times are never compared)
STATS = ("gain", "n", "failed", "unsettled", "t_s_mean", "t_s_median", "E_s_mean",
         "E_s_median", "E2_s_mean", "E2_s_median", "t_s_mean_uav", "t_s_mean_ugv",
         "t_s_median_uav", "t_s_median_ugv", "E_s_mean_uav", "E_s_mean_ugv", "unsettled_uav",
         "unsettled_ugv", "collided")


def _runs(controller: str, gain: float) -> list[dict]:
    from hmas.scenarios.formation import run_config, run_one

    cfg = run_config(GOLDEN["config"], controller, gain)
    return [run_one(cfg, i, derive_seed(SEED, i, 0)) for i in range(RUNS)]


def _batches():
    yield "MA", "MA", 1.0, GOLDEN["tests"]["same_effort"]["MA"]
    for test, t in GOLDEN["tests"].items():
        yield test, "SA", t["SA"]["gain"], t["SA"]


@pytest.mark.parametrize("name,controller,gain,stored", list(_batches()),
                         ids=[b[0] for b in _batches()])
def test_per_run_metrics_bit_identical(name, controller, gain, stored):
    """Every per-run metric equals the stored one exactly (no tolerance: same arithmetic)."""
    from hmas.scenarios.formation.run import batch_stats

    metrics = _runs(controller, gain)
    for lst, key in LISTS.items():
        ours = [float("nan") if m[key] is None else m[key] for m in metrics]
        ref = [float("nan") if v is None else v for v in stored[lst]]
        assert [repr(v) for v in ours] == [repr(v) for v in ref], (name, lst)
    stats = batch_stats(metrics, gain)
    for k in STATS:
        assert stats[k] == stored[k], (name, k, stats[k], stored[k])


@pytest.mark.slow
def test_whole_quick_experiment_bit_identical(tmp_path):
    """``run`` with the quick configuration and seed 7: tuning histories and statistics."""
    from hmas.campaign import CampaignOptions
    from hmas.scenarios.registry import ExperimentContext, get_experiment

    exp = get_experiment("formation")
    ctx = ExperimentContext(out=tmp_path, config=dict(GOLDEN["config"]), seed=SEED, quick=True,
                            campaign=CampaignOptions(workers=1, backend="serial",
                                                     progress=False))
    res = exp.run(ctx)
    for test, t in GOLDEN["tuning"].items():
        assert res["tuning"][test]["gain"] == t["gain"], test
        ours = [[st["runs"], st["target"], [list(h) for h in st["history"]]]
                for st in res["tuning"][test]["stages"]]
        ref = [[st["runs"], st["target"], st["history"]] for st in t["stages"]]
        assert ours == ref, test
    for test, t in GOLDEN["tests"].items():
        assert res["tests"][test]["mismatch"] == t["mismatch"], test
        for ctl in ("SA", "MA"):
            for k in STATS:
                assert res["tests"][test][ctl][k] == t[ctl][k], (test, ctl, k)
