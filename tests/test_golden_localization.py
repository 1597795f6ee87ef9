"""Golden regression of the localization experiment (issue 12).

``tests/golden/localization_reproduce_quick.json`` is the ``results.json`` of ``hmas reproduce
localization --quick --seed 7`` taken before active sensing moved onto :mod:`hmas.sim` and the
experiment became a package. The quick configuration is rerun in-process with seed 7 and every
stored metric compared **bit for bit** (floats with ``==``, NaN equal to NaN): the arithmetic is
unchanged by the move --

* the validation Monte Carlo is the same array code (same draws from the same seeds, the same
  batched Algorithm 1);
* the active-sensing loop draws the same bearings from the same Generator in the same order,
  re-estimates with the same warm start, and the single-integrator step ``p + T u`` is what the
  engine's Euler step computes (``x + dt f(x, u)`` with ``f = u``); sample times are ``k T``
  in both.

Not compared: wall times (machine dependent) and the figure file names (the run here is the pure
``compute(config, seed)``, which draws no figure; ``test_localization_validation`` checks the
files). Keys added after the golden was taken (e.g. the configuration) are not compared either;
every other golden key must still be present.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

GOLDEN = json.loads((Path(__file__).parent / "golden" / "localization_reproduce_quick.json")
                    .read_text())
MACHINE = ("validation_wall_time_s", "wall_time_s", "figures")


def _diff(want, got, path: str, out: list[str]) -> None:
    if isinstance(want, dict):
        if not isinstance(got, dict):
            out.append(f"{path}: expected a mapping, got {type(got).__name__}")
            return
        for k, v in want.items():
            if k in MACHINE:
                continue
            if k not in got:
                out.append(f"{path}.{k}: missing")
            else:
                _diff(v, got[k], f"{path}.{k}", out)
    elif isinstance(want, list):
        if not isinstance(got, list) or len(got) != len(want):
            out.append(f"{path}: expected a list of {len(want)}, got {got!r:.80}")
            return
        for i, (a, b) in enumerate(zip(want, got)):
            _diff(a, b, f"{path}[{i}]", out)
    elif isinstance(want, float) and isinstance(got, float) and math.isnan(want):
        if not math.isnan(got):
            out.append(f"{path}: expected NaN, got {got!r}")
    elif type(want) is not type(got) and not (isinstance(want, (int, float))
                                              and isinstance(got, (int, float))
                                              and not isinstance(got, bool)):
        out.append(f"{path}: expected {type(want).__name__} {want!r}, got {got!r}")
    elif want != got:
        out.append(f"{path}: expected {want!r}, got {got!r}")


@pytest.fixture(scope="module")
def results():
    from hmas.cli.reproduce import experiment_config
    from hmas.scenarios.config import from_mapping
    from hmas.scenarios.localization import LocalizationConfig, compute
    from hmas.scenarios.registry import get_experiment

    cfg = experiment_config(get_experiment("localization"), quick=True)  # as hmas reproduce
    assert cfg["runs"] == GOLDEN["trials"]
    return json.loads(json.dumps(compute(from_mapping(LocalizationConfig, cfg, "quick"),
                                         GOLDEN["seed"])[0]))


def test_quick_run_matches_golden_bit_for_bit(results):
    problems: list[str] = []
    _diff(GOLDEN, results, "results", problems)
    assert not problems, "\n".join(problems[:20])


def test_golden_comparison_can_fail():
    # the comparison itself: one changed float, a missing key, a changed list length
    problems: list[str] = []
    bad = json.loads(json.dumps(GOLDEN))
    bad["scenarios"]["S_a"]["J"] = math.nextafter(bad["scenarios"]["S_a"]["J"], math.inf)
    del bad["active_sensing"]["J_final"]
    bad["scenarios"]["S_b"]["iterations_histogram"].append(0)
    _diff(GOLDEN, bad, "r", problems)
    assert len(problems) == 3, problems
