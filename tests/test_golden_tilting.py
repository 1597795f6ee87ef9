"""Golden regression of the tilting experiment (issue 12).

``tests/golden/tilting_reproduce_quick.json`` is the ``results.json`` of ``hmas reproduce
tilting --quick --seed 7`` taken before the closed loop moved onto :mod:`hmas.sim`. Each quick
cell is rerun in-process through the experiment's per-run function and its metrics compared:

* ``diverged``, ``diverged_at_s``, ``fallbacks``, ``nmpc_steps``, ``N``, ``variant``,
  ``plant_params``: exactly (discrete outcomes);
* ``diverged_reason``: the same quantity and value to the golden file's two printed decimals (the
  wording changed on purpose: "attitude error 1.00 rad > 1.0 rad" read as a contradiction, the
  message now prints 4 significant digits and names the limit);
* ``e_p_cm``, ``e_p_max_cm``, ``e_theta_mrad``: bit-identical. The arithmetic is unchanged: the
  same CasADi plant function (RK4 of the accurate model built from the same expression, one
  call per controller interval), the same controller calls with the same inputs in the same
  order, the same averaging window. Any difference is a change of behaviour.

Regenerated for issue 18's clear-guess barrier start of the NMPC QPs
(:mod:`hmas.control.nmpc.barrier`): a QP whose warm start is clear of every bound starts HPIPM
from ``mu0 = 1e-3`` instead of the default, which changes the IPM's iterates but not the QP
solution beyond HPIPM's tolerance. The three error metrics of the five NMPC cells were
replaced by this test's own reruns (``_run_cell``); they moved by at most 8.4e-8 relative
(trajectory 3: ``e_p_cm`` 7.5479098 -> 7.5479105), 2e-9 or less elsewhere; every discrete
outcome (``fallbacks``, ``diverged``, ``nmpc_steps``...) and every FL value is the original.

The ``allocation`` section (the platform comparison of §4.2: ranks, hover thrust ratios, the
14 SLSQP minimum-effort problems) is recomputed too (:func:`test_allocation_study_matches_golden`):
ranks exactly, floats to 1e-9 relative, tilt angles to 1e-7 rad absolute. SLSQP's iterates
depend on the BLAS thread count: with BLAS pinned to one thread (what a campaign worker does)
against the unpinned process the golden was taken in, the tilts moved by up to 1.1e-8 rad (the
hover tilts are SLSQP's noise around 0, about 1e-8) and the efforts and thrust ratios by at
most 1.7e-11 relative; the tolerances are 10 and 60 times that, and an actual change of the
study moves these numbers by orders of magnitude more.

Wall times, solve times, real-time factors and the backend actually used are machine
dependent and never compared. The deterministic simulation has no noise; the seed is only
recorded.

Fast by default: two cells (an FL divergence and an NMPC tracking run, about 15 s together);
the remaining quick cells are ``slow``.
"""

import json
import re
from pathlib import Path

import pytest

pytest.importorskip("casadi")

GOLDEN = json.loads((Path(__file__).parent / "golden" / "tilting_reproduce_quick.json")
                    .read_text())
EXACT = ("diverged", "diverged_at_s", "fallbacks", "nmpc_steps", "N", "variant",
         "plant_params")
BITWISE = ("e_p_cm", "e_p_max_cm", "e_theta_mrad")
FAST = {("table_4_4", "FL", "3"), ("table_4_4", "NMPC", "1")}


def _cells():
    out = []
    for table in ("table_4_4", "table_4_5"):
        for col, by_key in GOLDEN[table].items():
            for key in by_key:
                fast = (table, col, key) in FAST
                out.append(pytest.param(table, col, key, id=f"{table}-{col}-{key}",
                                        marks=() if fast else pytest.mark.slow))
    return out


def _run_cell(table: str, column: str, key: str) -> dict:
    from hmas.scenarios.config import from_mapping
    from hmas.scenarios.tilting import TiltingConfig, cells, run_one

    config = dict(GOLDEN["config"])
    config["backend"] = GOLDEN["backend"]  # "auto" resolved to this when the golden was taken
    cfg = from_mapping(TiltingConfig, config, "tilting")
    cell = next(c for c in cells(cfg) if c["variant"] == GOLDEN["variant"]
                and (c["table"], c["column"], c["key"]) == (table, column, key))
    return run_one(cfg, cell, GOLDEN["seed"])


@pytest.mark.parametrize("table,column,key", _cells())
def test_quick_cell_matches_golden(table, column, key):
    want = GOLDEN[table][column][key]
    got = _run_cell(table, column, key)
    for k in EXACT:
        if k in want:
            assert got[k] == want[k], k
    for k in BITWISE:
        if k in want:
            assert got.get(k) == want[k], (k, got.get(k), want[k])
    if want.get("diverged_reason"):
        assert _reason(got["diverged_reason"]) == _reason(want["diverged_reason"]), \
            (got["diverged_reason"], want["diverged_reason"])


def _reason(text: str) -> tuple[str, float]:
    """("attitude error", 1.0) from "attitude error 1.003 rad > limit 1 rad" (either wording)."""
    m = re.match(r"(position error|attitude error) ([0-9.eE+-]+)", text)
    assert m, text
    return m.group(1), round(float(m.group(2)), 2)


def test_golden_covers_every_quick_cell():
    # the golden file holds 10 cells: NMPC and FL on trajectories 1-3 and on the two +20 %
    # mismatches of trajectory 2
    n = sum(len(v) for t in ("table_4_4", "table_4_5") for v in GOLDEN[t].values())
    assert n == 10


ANGLES = ("hover_alpha", "tilted_hover_alpha")


def _compare_study(got, want, path: str = "allocation") -> None:
    """Walk the golden ``allocation`` section: ints, strings and None exactly, floats to 1e-9
    relative (1e-12 absolute for the zeros of a rank-deficient matrix), the tilt angles
    (``ANGLES``) to 1e-7 rad absolute."""
    if isinstance(want, dict):
        assert sorted(got) == sorted(want), path
        for k in want:
            _compare_study(got[k], want[k], f"{path}.{k}")
    elif isinstance(want, list):
        assert len(got) == len(want), path
        angle = path.rsplit(".", 1)[-1] in ANGLES
        for i, (g, w) in enumerate(zip(got, want)):
            if angle:
                assert abs(g - w) <= 1e-7, (f"{path}[{i}]", g, w)
            else:
                _compare_study(g, w, f"{path}[{i}]")
    elif isinstance(want, float):
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12), (path, got, want)
    else:
        assert got == want, (path, got, want)


def test_allocation_study_matches_golden():
    from hmas.models.tilting.allocation import compare_platforms
    from hmas.models.tilting.params import get_params

    got = json.loads(json.dumps(compare_platforms(get_params(GOLDEN["params"]))))
    _compare_study(got, GOLDEN["allocation"])
    # the comparison is not empty: both platforms and all five hexarotor tilts are checked
    assert sorted(GOLDEN["allocation"]["hexarotor"]) == ["0", "10", "20", "30", "40"]
    assert GOLDEN["allocation"]["tilting_quad"]["rank"] == 4


def test_allocation_comparison_fails_on_a_moved_value():
    import copy

    want = GOLDEN["allocation"]
    moved = copy.deepcopy(want)
    moved["tilting_quad"]["tilted_hover_alpha"][0] += 1e-6
    with pytest.raises(AssertionError):
        _compare_study(moved, want)
    moved = copy.deepcopy(want)
    moved["hexarotor"]["20"]["hover_thrust_ratio"] *= 1 + 1e-8
    with pytest.raises(AssertionError):
        _compare_study(moved, want)
    _compare_study(copy.deepcopy(want), want)
