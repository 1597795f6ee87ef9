"""The one place where comparison rows get their verdicts.

:func:`evaluate` decides the verdict of every row an experiment declares
(:class:`hmas.report.comparison.Comparison`); :func:`counts` and :func:`status` summarise
the rows of one experiment. Rules:

* ``number`` rows: ``reproduced`` when ``|ours - thesis|`` is within the row's
  :class:`~hmas.report.comparison.Tolerance` band, else ``differs`` (with the declared
  reason, if any). A missing, non-numeric or non-finite ``ours`` is ``not run``, never
  ``reproduced``; an SE-based band without a finite standard error is ``inconclusive``.
* ``claim`` rows: ``claim holds`` iff the test's ``p_value < alpha``; ``claim fails`` iff
  ``p_opposite < alpha``; otherwise ``inconclusive`` (too few runs to decide). A claim
  without a test (or with N = 0) is ``not run``.
* ``by_construction``, ``info`` and ``not_run`` rows pass through and are never counted.

Legacy rows (:class:`hmas.report.types.Row`, whose verdict the experiment set itself) are
passed through with ``holds``/``fails`` renamed ``claim holds``/``claim fails``, until every
experiment declares :class:`~hmas.report.comparison.Comparison` rows.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from hmas.campaign.stats import is_finite as _finite
from hmas.errors import InvalidInputError
from hmas.report.comparison import VERDICTS, Comparison
from hmas.report.types import VERDICTS as LEGACY_VERDICTS
from hmas.report.types import Row

__all__ = ["VERDICTS", "Verdict", "evaluate", "is_counted", "is_explained", "counts", "status",
           "COUNTED_VERDICTS", "row_record"]

COUNTED_VERDICTS = ("reproduced", "differs", "claim holds", "claim fails", "inconclusive")
"""Verdicts a counted row can have (``not run`` of a counted row is shown, not counted)."""

_LEGACY = {"holds": "claim holds", "fails": "claim fails"}
_SLACK = 1e-9  # relative slack on a band edge (floating-point representation of the inputs)


@dataclass(frozen=True)
class Verdict:
    """The verdict of one row and why.

    Attributes
    ----------
    verdict : str
        One of :data:`hmas.report.comparison.VERDICTS` (``"invalid"`` only for a legacy
        row whose verdict is not a known one).
    reason : str
        Why: the difference against the band, the test's p-values, or the declared reason.
    """

    verdict: str
    reason: str


def _g(v: float) -> str:
    return f"{v:.3g}"


def _join(*parts: str) -> str:
    return "; ".join(p for p in parts if p)


def _number(row: Comparison) -> Verdict:
    tol = row.tolerance
    assert tol is not None  # guaranteed by Comparison for kind "number"
    ours = row.ours
    if ours is None or isinstance(ours, bool) or not _finite(ours):
        what = "no value" if ours is None else f"no finite number ({ours!r})"
        return Verdict("not run", _join(f"the stored results hold {what} for this row",
                                        row.reason))
    thesis = float(row.thesis)
    d = abs(float(ours) - thesis)
    band = tol.band(thesis, row.se)
    if math.isnan(band):
        return Verdict("inconclusive", _join(
            f"the tolerance is {tol.describe()} but the run has no finite standard error "
            "(too few runs)", row.reason))
    rule = f"{tol.describe(row.se)}: {tol.why}"
    if d <= band * (1 + _SLACK) + _SLACK * 1e-6 * abs(thesis):
        return Verdict("reproduced", f"|ours - thesis| = {_g(d)} ≤ {_g(band)} ({rule})")
    return Verdict("differs", _join(f"|ours - thesis| = {_g(d)} > {_g(band)} ({rule})",
                                    row.reason))


def _test_facts(t) -> str:
    """N, statistic, the two p-values, the CI and the detail of a test, in one clause."""
    parts = [f"N = {t.n}"]
    if t.statistic is not None:
        parts.append(f"statistic {_g(t.statistic)}")
    if t.p_value is not None and t.p_opposite is not None:
        parts.append(f"p = {_g(t.p_value)}, opposite p = {_g(t.p_opposite)}")
    if t.ci is not None:
        parts.append(f"CI [{_g(t.ci[0])}, {_g(t.ci[1])}]")
    return ", ".join(parts) + (f"; {t.detail}" if t.detail else "")


def _claim(row: Comparison) -> Verdict:
    t = row.test
    if t is None or t.n == 0:
        return Verdict("not run", row.reason or "no test of this claim was run")
    facts = _test_facts(t)
    if t.p_value is None or t.p_opposite is None:
        return Verdict("inconclusive", _join(f"too few runs for {t.name} ({facts})", row.reason))
    held, failed = t.p_value < t.alpha, t.p_opposite < t.alpha
    if held and failed:
        return Verdict("inconclusive", f"{t.name} is significant both ways ({facts})")
    if held:
        return Verdict("claim holds", f"p < α = {t.alpha:g} ({facts})")
    if failed:
        return Verdict("claim fails", _join(f"the opposite is significant: p < α = {t.alpha:g} "
                                            f"({facts})", row.reason))
    return Verdict("inconclusive", _join(f"neither direction significant at α = {t.alpha:g} "
                                         f"({facts})", row.reason))


def evaluate(row: Comparison | Row) -> Verdict:
    """The verdict of one row (see the module docstring for the rules).

    Parameters
    ----------
    row : Comparison or Row
        A declared row, or a legacy row with a verdict set by its experiment.

    Returns
    -------
    Verdict

    Raises
    ------
    InvalidInputError
        If ``row`` is neither a :class:`Comparison` nor a legacy :class:`Row`.
    """
    if isinstance(row, Comparison):
        if row.kind == "number":
            return _number(row)
        if row.kind == "claim":
            return _claim(row)
        if row.kind == "by_construction":
            return Verdict("by construction", row.reason)
        if row.kind == "not_run":
            return Verdict("not run", row.reason)
        return Verdict("info", row.reason)
    if isinstance(row, Row):
        v = _LEGACY.get(row.verdict, row.verdict)
        if row.verdict not in LEGACY_VERDICTS or v not in VERDICTS:
            return Verdict("invalid", f"invalid verdict {row.verdict!r} set by the experiment")
        return Verdict(v, "set by the experiment (legacy row)")
    raise InvalidInputError(f"a report row must be a hmas.report.comparison.Comparison, "
                            f"got {type(row).__name__}")


def is_counted(row: Comparison | Row, verdict: Verdict | None = None) -> bool:
    """Whether the row's verdict counts in the totals: declared counted and decided
    (``reproduced``, ``differs``, ``claim holds``, ``claim fails``, ``inconclusive``)."""
    v = (verdict or evaluate(row)).verdict
    if isinstance(row, Comparison):
        return row.counted and v in COUNTED_VERDICTS
    return v in COUNTED_VERDICTS and v != "inconclusive"


def is_explained(row: Comparison | Row) -> bool:
    """Whether a difference is explained: a declared reason or an errata link."""
    if isinstance(row, Comparison):
        return bool(row.reason.strip() or row.errata)
    return bool(str(row.note).strip())


def counts(rows: Iterable[Comparison | Row]) -> dict[str, int]:
    """Rows per verdict.

    Returns
    -------
    dict
        One key per verdict of :data:`~hmas.report.comparison.VERDICTS` (the five decided
        verdicts count counted rows only; ``by construction``, ``not run`` and ``info`` count
        every row with that verdict), plus ``"uncounted"`` (decided rows declared
        ``counted=False``), ``"differs explained"`` (counted ``differs`` rows with a reason
        or errata link) and ``"invalid"`` (legacy rows with an unknown verdict).
    """
    c = {v: 0 for v in VERDICTS}
    c.update({"uncounted": 0, "differs explained": 0, "invalid": 0})
    for row in rows:
        v = evaluate(row)
        if v.verdict == "invalid":
            c["invalid"] += 1
        elif v.verdict in COUNTED_VERDICTS and not is_counted(row, v):
            c["uncounted"] += 1
        else:
            c[v.verdict] += 1
            if v.verdict == "differs" and is_explained(row):
                c["differs explained"] += 1
    return c


_LABELS = (("reproduced", "reproduced"), ("differs", "differs"),
           ("claim holds", "claims held"), ("claim fails", "claims failed"),
           ("inconclusive", "inconclusive"), ("not run", "not run"),
           ("by construction", "by construction"), ("info", "info"),
           ("uncounted", "shown only"), ("invalid", "invalid verdicts"))


def status(c: dict[str, int], run_status: str = "ok", problem: str = "") -> str:
    """The status string of one experiment, e.g.
    ``"reproduced 19 · differs 4 (explained) · claims failed 1"``.

    Never ``"ok"``: an experiment that ran is described by its counts; one whose results are
    damaged or unreadable is ``"damaged: <why>"``; a failed or skipped run keeps its status
    from ``status.json`` with the counts appended.

    Parameters
    ----------
    c : dict
        From :func:`counts`.
    run_status : str
        From ``status.json`` (``ok``, ``failed: ...``, ``skipped: ...``, ``not run``).
    problem : str
        Why the section is missing or damaged ("" if none).
    """
    parts = []
    for key, label in _LABELS:
        n = int(c.get(key, 0))
        if not n:
            continue
        s = f"{label} {n}"
        if key == "differs":
            e = int(c.get("differs explained", 0))
            s += " (explained)" if e == n else (f" ({e} explained)" if e else " (unexplained)")
        parts.append(s)
    text = " · ".join(parts)
    if run_status.startswith(("skipped", "failed")):
        return f"{run_status} · {text}" if text else run_status
    if problem:
        return f"damaged: {problem}" + (f" · {text}" if text else "")
    if run_status not in ("ok", ""):
        return f"{run_status} · {text}" if text else run_status
    return text or "no comparison rows"


def _jsonable(v: Any) -> Any:
    """Plain JSON value (numpy scalars to Python, NaN/inf to None, tuples to lists)."""
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return v
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if hasattr(v, "dtype") and hasattr(v, "tolist"):  # numpy scalars and arrays
        return _jsonable(v.tolist())
    try:
        f = float(v)
    except (TypeError, ValueError):
        return str(v)
    if not math.isfinite(f):
        return None
    if isinstance(v, int) or (hasattr(v, "dtype") and getattr(v.dtype, "kind", "") in "iu"):
        return int(v)
    return f


def row_record(experiment: str, row: Comparison | Row) -> dict:
    """The ``summary.json`` record of one row: ``{experiment, quantity, source, thesis, ours,
    unit, tolerance: {kind, value, why} | None, verdict, counted, reason, test?}`` (plus
    ``errata``, ``se`` and ``kind`` when present)."""
    v = evaluate(row)
    rec: dict[str, Any] = {"experiment": experiment, "quantity": row.quantity,
                           "source": row.source, "thesis": _jsonable(row.thesis),
                           "ours": _jsonable(row.ours), "unit": row.unit}
    if isinstance(row, Comparison):
        rec["kind"] = row.kind
        rec["tolerance"] = None if row.tolerance is None else row.tolerance.to_dict()
        if row.se is not None:
            rec["se"] = _jsonable(row.se)
    else:
        rec["kind"] = "legacy"
        rec["tolerance"] = {"kind": "legacy", "value": None, "why": str(row.tolerance)}
    rec.update({"verdict": v.verdict, "counted": is_counted(row, v), "reason": v.reason})
    if isinstance(row, Comparison):
        if row.test is not None:
            rec["test"] = row.test.to_dict()
        if row.errata:
            rec["errata"] = row.errata
    return rec
