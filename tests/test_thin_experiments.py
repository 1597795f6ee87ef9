"""Shared experiment plumbing: the registry's check -> compute -> figures -> results.json
shape (:func:`hmas.scenarios.registry.config_run`) and the tilting trace decimation."""

import json
import math
from dataclasses import dataclass

import numpy as np
import pytest

from hmas.errors import InvalidConfigError
from hmas.scenarios.config import setting
from hmas.scenarios.registry import ExperimentContext, config_run, register_config, unregister


@dataclass(frozen=True)
class _Toy:
    runs: int = setting(3, minimum=1, doc="runs")


def test_config_run_checks_computes_draws_and_writes_results(tmp_path):
    seen = {}

    def compute(cfg, ctx):
        seen["cfg"] = cfg
        return {"runs": cfg.runs, "mean": np.float64(0.5), "bad": math.nan}

    def figures(cfg, results, out):
        (out / "a.png").write_bytes(b"")
        return [out / "a.png"]

    run = config_run(_Toy, "toy", compute, figures, indent=1)
    ctx = ExperimentContext(out=tmp_path, config={"runs": 2}, seed=0, quick=False, campaign=None)
    res = run(ctx)
    assert seen["cfg"] == _Toy(runs=2)
    stored = json.loads((tmp_path / "results.json").read_text())
    assert stored == res == {"runs": 2, "mean": 0.5, "bad": None, "figures": ["a.png"]}
    assert (tmp_path / "results.json").read_text().startswith('{\n "runs"')  # indent 1
    with pytest.raises(InvalidConfigError, match="toy.runs"):
        run(ExperimentContext(out=tmp_path, config={"runs": 0}, seed=0, quick=False,
                              campaign=None))


def test_register_config_takes_exactly_one_of_run_and_compute():
    try:
        exp = register_config("toy_thin", "t", _Toy, compute=lambda c, x: {}, report=None,
                              quick={}, chapter="")
        assert exp.defaults == {"runs": 3}
        for kw in ({}, {"run": lambda ctx: {}, "compute": lambda c, x: {}}):
            with pytest.raises(InvalidConfigError, match="exactly one"):
                register_config("toy_thin2", "t", _Toy, report=None, quick={}, chapter="", **kw)
    finally:
        unregister("toy_thin")
        unregister("toy_thin2")


def test_tilting_trace_takes_every_kth_logged_sample_rounded():
    pytest.importorskip("casadi")
    from hmas.sim.systems.tilting import SimResult, trace

    t = np.arange(101) * 0.01
    x = np.zeros((101, 25))
    x[:, 0] = 0.123456789
    x[:, 13:17] = 0.5
    x[:, 21:25] = 2 * math.pi  # 1 turn/s = 60 rpm
    res = SimResult(metrics={}, t=t, x=x, p_ref=np.zeros((101, 3)))
    tr = trace(res, 0.02, 0.01)
    assert tr["t"] == [round(v, 4) for v in t[::2]] and len(tr["t"]) == 51
    assert tr["e_p_cm"][0] == 12.3457 and tr["xy"][0] == [0.1235, 0.0]
    assert tr["alpha"][3] == [0.5] * 4 and tr["w_rpm"][0] == [60.0] * 4
    assert len(trace(res, 0.001, 0.01)["t"]) == 101  # never finer than the log


def test_item_type_accepts_only_items_of_that_type():
    from hmas.scenarios.config import from_mapping

    @dataclass(frozen=True)
    class Horizons:
        N: list = setting([50], minimum=1, item_type=int, doc="horizons")
        pct: list = setting([5], doc="percent")  # no item_type: floats accepted

    assert from_mapping(Horizons, {"N": [3, 4], "pct": [7.5]}, "h") == Horizons([3, 4], [7.5])
    with pytest.raises(InvalidConfigError, match=r"h.N: \[2.5\] not accepted \(horizons\); "
                                                 r"each item an integer"):
        from_mapping(Horizons, {"N": [3, 2.5]}, "h")
