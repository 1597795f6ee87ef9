"""Golden regression of the landing experiment (issue 12).

``tests/golden/landing_reproduce_quick.json`` is the ``results.json`` of ``hmas reproduce
landing --quick --seed 7`` taken before the closed loop moved onto :mod:`hmas.sim` (traces
stripped). Each of the four campaign runs (three missions and the decoder study) is rerun
in-process through the experiment's per-run function with the campaign's per-run seed
(``derive_seed(7, i)``, recorded in each mission's ``seed``) and compared:

* every mission metric except the machine-dependent ones: **bit-identical**. The arithmetic is
  unchanged by the move onto the engine: the same RK4 of (5.3)-(5.4) at the same step, the
  same rate PID / allocation at the plant rate, the same sensor streams drawn in the same
  order, the same controller calls with the same inputs, the same ground-contact rule. Any
  difference is a change of behaviour. (The quick configuration passes ``tracking_duration =
  12 s`` explicitly, so the issue-13 change of the *default* tracking end does not touch it.)
* the decoder study (Fig. 5.3): bit-identical (pure NumPy/SciPy from the same seed).

Issue 14 added keys to every mission's metrics (the typed outcome and the innovation gate's
counts, the field-of-view counts): they are not in the golden file and are checked here by
value instead (``ADDED``): the three thesis missions land (``outcome == "landed"``) and refuse
no sample. The thesis presets (:meth:`LandingMission.preset`) keep the thesis' KF without an
innovation gate (``gate_prob = 1.0``, a named option): with the library's default gate (0.9999)
the simulation mission refuses 5 decoded positions and its metrics change. Every metric that
existed before stays bit-identical: the new supervisor timeouts and the touchdown detection in
every phase do not fire in these runs.

Regenerated for issue 14's touchdown rule of the thesis presets (the presets now land under
thrust, :func:`hmas.control.landing.supervisor.touchdown_rule`: descent to -3 σ_z, motors
cut after 0.5 s below 3 σ_z moving by under 0.15 m/s x the dwell; the former rule, a cut at
the first estimate below 1.5 cm, stays ``touchdown="cut"``). The new values were computed by
this test's own reruns (``mission_run`` of each mission, backend CasADi) and written over the
old ones, per metric and mission, only where they differed; every other metric kept its
value bit-identical. What changed, and why:

* ``t_landed``, ``landing_duration_s``, ``transitions`` (the time of ``landed``): the cut now
  waits for the dwell on the deck and, in the descent, for the profile's end (simulation
  5.13 -> 5.25 s, experiment 4.32 -> 5.01 s, experiment with integral action 5.10 ->
  5.52 s);
* ``t_touchdown``, ``contact_vz_mps``, ``descent_vz_at_cut_mps``: the contact is reached
  under thrust, not in a free fall from the cut (contact speed simulation 0.61 -> 0.09 m/s,
  experiment 0.51 -> 0.27 m/s, with integral action 0.53 -> 0.06 m/s);
* ``touchdown_error_m``, ``max_xy_error_tracking_m`` and ``..._after_start_m`` (both end at
  the touchdown; simulation only, 0.37397 -> 0.37403 m): the contact happens at another time;
* ``invalid_bearing``: the vehicle stays on the deck longer under thrust, where the bearing
  to the platform is near the horizon and the decoder refuses it.

Unchanged (bit-identical) in all three: every take-off, approach and tracking metric
(``t_track``, ``t_converged``, ``t_land_cmd``, ``hover_altitude_m``,
``thrust_over_nominal``, ...) — the rule acts only below 3 σ_z.

Regenerated again for issue 18's clear-guess barrier start of the NMPC QPs
(:mod:`hmas.control.nmpc.barrier`: HPIPM starts a QP whose warm start is clear of the bounds
from ``mu0 = 1e-3``; the QP solution is the same to HPIPM's tolerance, the iterates are not):
``contact_vz_mps``, ``descent_vz_at_cut_mps``, ``hover_altitude_m``, ``thrust_over_nominal``,
``touchdown_error_m`` and the two ``max_xy_error_tracking*`` maxima of the three missions
were replaced by this test's reruns. The largest change is 2.3e-9 relative
(``descent_vz_at_cut_mps`` of the simulation mission); every time, transition and count is
the original.

Never compared: ``solve_ms_median`` / ``solve_ms_p99`` (wall time of the solver) and
``backend`` (``"auto"`` resolves to what is installed; the reruns pin ``"casadi"``, the
backend the golden file was taken with).
"""

import json
from pathlib import Path

import pytest

pytest.importorskip("casadi")

GOLDEN = json.loads((Path(__file__).parent / "golden" / "landing_reproduce_quick.json")
                    .read_text())
MACHINE = {"solve_ms_median", "solve_ms_p99", "backend"}
# results.json adds these in the aggregation, not in the per-run function
AGGREGATED = {"hover_thrust_n"}
MISSIONS = ("simulation", "experiment", "experiment_integral")
# issue 14: keys the golden file predates, with the values the thesis missions must have
ADDED = {"outcome": "landed", "outcome_kind": "landed", "abort_reason": None,
         "rejected_position": 0, "rejected_altitude": 0, "gap_holds": 0, "solver_lost": 0,
         "fov_exits": 0, "fov_recoveries": 0, "fov_samples_lost": 0, "fov_exits_airborne": 0,
         "fov_samples_lost_airborne": 0}


def _config() -> dict:
    # the golden file was taken where "auto" resolved to CasADi; with acados installed (it is in
    # the ``all`` extra) "auto" picks acados, whose solver agrees only to ~1e-11: pin CasADi
    return {**GOLDEN["config"], "backend": "casadi"}


@pytest.mark.parametrize("index, mission", [
    pytest.param(i, m, marks=pytest.mark.slow if m == "experiment_integral" else ())
    for i, m in enumerate(MISSIONS)])
def test_quick_mission_matches_golden(index, mission):
    from hmas.campaign import derive_seed
    from hmas.scenarios.landing import mission_run

    gold = GOLDEN[mission]
    seed = derive_seed(GOLDEN["seed"], index)
    assert seed == gold["seed"]
    got = mission_run(_config(), index, seed)
    got = {k: v for k, v in got.items() if k != "trace"}
    assert {k: got.get(k) for k in ADDED} == ADDED
    assert isinstance(got["success"], bool)
    keys = (set(gold) | set(got)) - MACHINE - AGGREGATED - set(ADDED) - {"success"}
    diff = {k: (got.get(k), gold.get(k)) for k in sorted(keys)
            if json.loads(json.dumps(got.get(k))) != gold.get(k)}
    assert not diff, diff


def test_quick_decoder_study_matches_golden():
    from hmas.campaign import derive_seed
    from hmas.scenarios.landing import mission_run

    got = mission_run(_config(), 3, derive_seed(GOLDEN["seed"], 3))
    assert json.loads(json.dumps(got["decoder_study"])) == GOLDEN["decoder_study"]
