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
