"""Comparison rows of the tilting experiment, declared from stored results (no verdicts here:
:func:`hmas.report.verdicts.evaluate` decides).

Tolerances: a Table 4.4-4.5 error is compared at the thesis' printed precision (the number
stands for ``printed ± half a step``); the simulation is deterministic, so there is no
sampling uncertainty to add. Whether a run is tracked or not ('-') is a discrete outcome,
compared exactly. Rows of a run whose window differs from the thesis' (20 s runs, errors over
5-20 s; e.g. ``--quick``) are shown with their verdict but not counted. Where two
accurate-model variants ran the same cell, an info row says how much of the attitude-error
gap to Table 4.4 the rotor terms explain (issue 13, fidelity question 2).
"""

from __future__ import annotations

from pathlib import Path

from hmas.report import comparison as cmp
from hmas.report.comparison import Section, Tolerance, info, not_run, number
from hmas.scenarios.reference import thesis_values

__all__ = ["THESIS_4_4", "THESIS_4_5", "rows", "section"]

_REF = thesis_values("tilting")
THESIS_4_4 = {c: {int(t): None if v == "-" else tuple(v) for t, v in d.items()}
              for c, d in _REF["table_4_4"].items()}
"""Table 4.4 as printed: controller -> trajectory id -> (ê_p [cm], ê_θ [mrad]) as text, None
for '-' (not tracked)."""
THESIS_4_5 = {c: {k: None if v == "-" else tuple(v) for k, v in d.items()}
              for c, d in _REF["table_4_5"].items()}
"""Table 4.5 (trajectory 2) as printed: controller -> plant mismatch (``"k_m+5"``) ->
(ê_p [cm], ê_θ [mrad]) as text, None for '-' (not tracked)."""
TRACKED = Tolerance("absolute", 0.5, "a discrete outcome (tracked = 1, '-' = 0): exact")
_WHY = {
    "physical": ("plant with the corrected rotor terms; the published tables were computed "
                 "with the printed ones", "rotor-model-conservation"),
    "thesis": ("rotor terms as printed; the remaining causes: parameters and weights of the "
               "authors' code vs Table 4.3, Simulink/MATMPC vs this RK4/RTI",
               "authors-code-parameters"),
    "FL": ("FL gains not printed (the authors' code's are used), potential reconstructed",
           "fl-gains-not-printed"),
}


def _tables(results: dict) -> list[tuple[str, dict]]:
    order = results.get("variants_run") or [results.get("variant", "physical")]
    return [(v, results if i == 0 else results.get("variants", {}).get(v, {}))
            for i, v in enumerate(order)]


def _group(tabs: list, where: tuple, thesis, source: str, label: str, ctrl: str, counted: bool,
           note: str, errata: str = "") -> list:
    """The rows of one cell for every variant run; one "not run" row if none ran it."""
    table, column, key = where
    got = [(v, tab.get(table, {}).get(column, {}).get(key)) for v, tab in tabs]
    printed = "-" if thesis is None else " / ".join(thesis)
    if all(c is None for _, c in got):
        return [not_run(f"{label} ê_p, ê_θ", source, printed, "cell not in this configuration "
                        "(e.g. --quick)", unit="cm / mrad")]
    out = []
    for v, cell in got:
        lab = f"{label} [{v}]"
        if cell is None:
            out.append(not_run(f"{lab} ê_p, ê_θ", source, printed, f"cell not run for the {v} "
                               "variant in this configuration", unit="cm / mrad"))
            continue
        if cell.get("error"):
            out.append(not_run(f"{lab} tracked", source, thesis is not None,
                               f"run failed: {cell['error']}"))
            continue
        why, anchor = _WHY["FL" if ctrl == "FL" else v]
        kw = dict(counted=counted, reason=why, errata=errata or anchor)
        div = bool(cell.get("diverged"))
        ours = (f"diverged at {cell.get('diverged_at_s')} s: {cell.get('diverged_reason')}" if div
                else f"ê_p {cell['e_p_cm']:.3g} cm, ê_θ {cell['e_theta_mrad']:.3g} mrad")
        out.append(number(f"{lab} tracked", source, 0 if thesis is None else 1, 0 if div else 1,
                          TRACKED, note=f"{ours}; {note}", key=f"{cell.get('variant', v)}:"
                          f"{label}.diverged", exact_match_why="decided by the closed-loop run, "
                          "not configured", **kw))
        if thesis is not None and not div:
            out += [cmp.printed(f"{lab} {q}", source, th, cell[k], f"printed precision of "
                                f"{source}; deterministic run", unit=unit, note=note,
                                key=f"{label}.{k}", **kw)
                    for q, unit, k, th in (("ê_p", "cm", "e_p_cm", thesis[0]),
                                           ("ê_θ", "mrad", "e_theta_mrad", thesis[1]))]
    return out


def rows(results: dict) -> list:
    """Every Table 4.4 / 4.5 cell beside ours (one group of rows per variant run), the
    rotor-term share of the attitude gap, trajectory limits, timing, allocation."""
    out: list = []
    tabs = _tables(results)
    win = results.get("window_s") or [None, None]
    counted = list(win) == [5.0, 20.0]
    note = (f"params={results.get('params')}, backend={results.get('backend')}, NMPC weights="
            f"{results.get('config', {}).get('nmpc_weights', 'table_4_3')}" +
            ("" if counted else f"; window {win} s ≠ the thesis' [5, 20] s: not counted"))
    for ctrl in ("NMPC", "FL"):
        for tid in range(1, 7):
            out += _group(tabs, ("table_4_4", ctrl, str(tid)), THESIS_4_4[ctrl][tid],
                          "Table 4.4", f"{ctrl} traj {tid}", ctrl, counted, note)
    ext = sorted({c for _, tab in tabs for c in tab.get("table_4_4", {})
                  if c.startswith("NMPC_N")} | {"NMPC_N50", "NMPC_N60"})
    for col in ext:
        n, _, w = col[6:].partition("_")
        out += _group(tabs, ("table_4_4", col, "6"), THESIS_4_4["NMPCe"][6], "Table 4.4",
                      f"NMPCe (N={n}{', ' + w + ' weights' if w else ''}) traj 6", "NMPC",
                      counted, note, errata="authors-code-parameters" if w else "nmpce-horizon")
    for ctrl in ("NMPC", "FL"):
        for key, th in THESIS_4_5[ctrl].items():
            out += _group(tabs, ("table_4_5", ctrl, key), th, "Table 4.5",
                          f"{ctrl} traj 2, {key}%", ctrl, counted, note,
                          errata="mismatch-parameter-name")
    out += _gap_rows(tabs)
    for tid, d in results.get("trajectory_limits", {}).items():
        for q, unit, ours, th in (("v_r,max", "m/s", d["v_max"], d["thesis"][0]),
                                  ("a_r,max", "m/s²", d["a_max"], d["thesis"][1])):
            out.append(cmp.printed(f"traj {tid} {q}", "Table 4.4", f"{th:g}", ours,
                                   "printed precision", unit=unit, precision=2,
                                   note="smoothed reference, t in [0, 4π]"))
    t44 = tabs[0][1].get("table_4_4", {})
    sm = sorted(c["solve_ms_median"] for c in t44.get("NMPC", {}).values()
                if c.get("solve_ms_median") is not None)
    if sm:
        out.append(info("NMPC N=30 solve time, median over runs", "§4.4.2",
                        "real time at 10 ms", sm[len(sm) // 2], unit="ms", precision=2,
                        note=f"wall time per RTI step incl. Python, backend "
                             f"{results.get('backend')}, shared machine; speed: hmas bench"))
    al = results.get("allocation")
    if al:
        tq = al["tilting_quad"]
        exact = Tolerance("absolute", 0.5, "an integer rank: exact")
        out.append(number("tilting quad rank F(α), any fixed α", "§4.2.1, Table 1.1", 4,
                          min(tq["rank"], tq["rank_tilted"]), exact,
                          exact_match_why="computed from the allocation matrix",
                          note=f"extended [F, ∂Fū/∂α] rank {tq['extended_rank']}"))
        for g, h in al["hexarotor"].items():
            if float(g) > 0:
                out.append(number(f"hexarotor (γ = {g}°) rank F", "Table 1.1", 6, h["rank"],
                                  exact, exact_match_why="computed from the allocation matrix"))
        best = max(h["max_lateral_accel"] for h in al["hexarotor"].values())
        out.append(info("tilting quad both agile and efficient", "§4.2.1", "holds (qualitative)",
                        f"lateral {tq['max_lateral_accel']:.2f} m/s² (best hexarotor "
                        f"{best:.2f}); hover thrust/weight {tq['hover_thrust_ratio']:.3f}",
                        note="indices of hmas.models.tilting.allocation; no statistical test "
                             "applies to a deterministic index"))
    return out


def _gap_rows(tabs: list) -> list:
    """Share of the Table 4.4 attitude-error gap explained by the rotor terms, for every
    NMPC cell run with both variants: (ê_θ[physical] - ê_θ[thesis]) / (ê_θ[physical] -
    printed)."""
    by = dict(tabs)
    if not {"physical", "thesis"} <= set(by):
        return [not_run("NMPC ê_θ gap explained by the rotor terms", "Table 4.4", "-",
                        "needs both accurate-model variants on the same cells")]
    out = []
    for tid in range(1, 6):
        a, b = (by[v].get("table_4_4", {}).get("NMPC", {}).get(str(tid)) or {}
                for v in ("physical", "thesis"))
        if a.get("e_theta_mrad") is None or b.get("e_theta_mrad") is None:
            continue
        th = float(THESIS_4_4["NMPC"][tid][1])
        gap = a["e_theta_mrad"] - th
        share = (a["e_theta_mrad"] - b["e_theta_mrad"]) / gap if gap else float("nan")
        out.append(info(f"NMPC traj {tid} ê_θ gap to Table 4.4 explained by the rotor terms",
                        "Table 4.4", "-", round(100 * share), unit="%",
                        errata="rotor-model-conservation",
                        note=f"ê_θ physical {a['e_theta_mrad']:.3g}, thesis variant "
                             f"{b['e_theta_mrad']:.3g}, printed {th:g} mrad; the rest: "
                             "parameters/weights/solver (docs/tilting.md)"))
    return out


def _nmpce_text(tab: dict) -> str:
    """What the NMPCe diagnostic cells of this run show (fidelity question 1)."""
    t44 = tab.get("table_4_4", {})
    parts = []
    for n in (50, 60):
        got = {w: t44.get(f"NMPC_N{n}{w}", {}).get("6") for w in
               ("", "_authors_repo", "_terminal_authors_repo")}
        if got[""] is None or not any(got[w] for w in got if w):
            continue
        say = {w: "not run" if c is None else "diverged" if c.get("diverged") else
               f"tracked (ê_p {c['e_p_cm']:.3g} cm)" for w, c in got.items()}
        parts.append(f"NMPCe N = {n} on trajectory 6: Table 4.3 weights {say['']}; authors' "
                     f"W_p = 50 {say['_authors_repo']}; W_p = 50 on the terminal cost only "
                     f"{say['_terminal_authors_repo']}.")
    return " ".join(parts) + (" " if parts else "")


def section(results: dict, out: Path) -> Section:
    """The report section of the tilting experiment from its stored ``results.json``."""
    tabs = _tables(results)
    text = (f"Parameter set **{results.get('params')}**, NMPC backend "
            f"**{results.get('backend')}**, accurate-model variants run: "
            f"**{', '.join(v for v, _ in tabs)}** (primary first: `table_4_4` / `table_4_5` in "
            "results.json, the others under `variants`). The library default is **physical** "
            "(rotor terms corrected, see errata.md#rotor-model-conservation); the published "
            "tables were computed with the printed terms (**thesis** variant). Errors are "
            "compared at the printed precision of Tables 4.4-4.5; a run that is tracked where "
            "the thesis prints '-' (or the reverse) differs. Rows of runs whose window is not "
            f"the thesis' 5-20 s are not counted (this run: {results.get('window_s')} s). "
            f"Divergence: {results.get('divergence')}. {_nmpce_text(tabs[0][1])}"
            "Fidelity questions (NMPCe divergence, attitude-error gap): docs/tilting.md.")
    return Section(experiment="tilting", title="Tilting quadrotor: NMPC vs FL (thesis ch. 4)",
                   rows=rows(results), figures=[out / f for f in results.get("figures", [])],
                   text=text, params={"params": results.get("params"),
                                      "variants": [v for v, _ in tabs],
                                      "backend": results.get("backend")})
