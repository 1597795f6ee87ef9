"""Declared comparison rows: what an experiment states about the thesis and this run.

An experiment's presenter (:mod:`hmas.report.experiments`) returns a :class:`Section` whose
rows are :class:`Comparison` objects. A row *declares* the thesis value (with its source and
printed precision), our value read from the stored results, and how the two are to be compared (a
:class:`Tolerance` with its justification, or a :class:`ClaimTest` for a qualitative claim).
It never carries a verdict: the verdict is decided in one place, by
:func:`hmas.report.verdicts.evaluate`, so every experiment is judged by the same rules.

Row kinds
---------
``number``
    A published number beside ours, compared within ``tolerance``; counted.
``claim``
    A qualitative claim of the thesis ("SA needs less energy than MA"), decided by a
    statistical test on paired runs (:func:`paired_test`, :func:`one_sample_test`); counted.
``by_construction``
    A value that equals the thesis because the run was configured or tuned from it (a tuned
    setting time, a tracking duration taken from the thesis, a check the run would have
    raised on otherwise). Shown with ``reason``, never counted.
``info``
    A number of ours without a thesis counterpart, or shown for context only; never counted.
``not_run``
    A row this run could not produce (too few runs, a backend missing); ``reason`` says why;
    never counted.

Tolerance kinds
---------------
``relative``
    ``|ours - thesis| <= value * |thesis|``; ``value`` in (0, 1) (a band of 100 % or more
    contains zero and cannot fail).
``absolute``
    ``|ours - thesis| <= value``, in the row's unit.
``se``
    ``|ours - thesis| <= value * se``, with ``se`` the standard error of ``ours`` measured by
    the run itself (the row's ``se`` field).
``printed``
    ``value`` is the printed step of the thesis number (0.01 for "0.12"); the thesis number
    stands for the interval ``thesis ± value/2``, so ``|ours - thesis| <= value/2``. When the
    row gives ``se``, our own sampling uncertainty is added: ``<= value/2 + 2 se``.

The statistics (:class:`ClaimTest`, :func:`paired_test`, :func:`one_sample_test`) live in
:mod:`hmas.campaign.stats` and are re-exported here (an experiment's run that stores a test
imports them from there); the thesis values rows compare against are
:func:`hmas.scenarios.reference.thesis_values`. This module imports nothing from hmas but
:mod:`hmas.errors` and :mod:`hmas.campaign.stats`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import Any

from hmas.campaign.stats import ClaimTest, one_sample_test, paired_test
from hmas.campaign.stats import is_finite as _finite
from hmas.campaign.stats import is_real as _is_real
from hmas.errors import InvalidInputError

__all__ = ["VERDICTS", "KINDS", "TOLERANCE_KINDS", "UNCOUNTED_KINDS", "Tolerance", "ClaimTest",
           "Comparison", "Section", "paired_test", "one_sample_test", "printed_step", "number",
           "printed", "claim", "by_construction", "info", "not_run"]

VERDICTS = ("reproduced", "differs", "claim holds", "claim fails", "inconclusive",
            "by construction", "not run", "info")
"""Every verdict :func:`hmas.report.verdicts.evaluate` can give."""

KINDS = ("number", "claim", "by_construction", "info", "not_run")
"""Row kinds of :class:`Comparison`."""

UNCOUNTED_KINDS = ("by_construction", "info", "not_run")
"""Row kinds that are shown but never counted."""

TOLERANCE_KINDS = ("relative", "absolute", "se", "printed")
"""Kinds of :class:`Tolerance`."""

_ANCHOR = re.compile(r"^[a-z0-9]+(?:-[a-z0-9]+)*$")


@dataclass(frozen=True)
class Tolerance:
    """How far ours may be from the thesis number and still count as reproduced.

    Parameters
    ----------
    kind : {"relative", "absolute", "se", "printed"}
        See the module docstring for the rule of each kind.
    value : float
        Relative fraction in (0, 1), absolute band (row unit, > 0), number of standard errors
        (> 0), or printed step (> 0) of the thesis number.
    why : str
        One-line justification of the band (required, non-empty): the printed precision, the
        measured uncertainty, or a stated physical reason.

    Raises
    ------
    InvalidInputError
        Unknown kind, a value that is not a positive finite number (or a relative value of
        1 or more), or an empty ``why``.
    """

    kind: str
    value: float
    why: str

    def __post_init__(self) -> None:
        if self.kind not in TOLERANCE_KINDS:
            raise InvalidInputError(f"tolerance kind {self.kind!r} is not one of "
                                    f"{', '.join(TOLERANCE_KINDS)}")
        if not _finite(self.value) or float(self.value) <= 0:
            raise InvalidInputError(f"tolerance value must be a positive finite number, "
                                    f"got {self.value!r}")
        if self.kind == "relative" and float(self.value) >= 1:
            raise InvalidInputError(f"a relative tolerance of {self.value!r} (100 % or more) "
                                    "contains zero and cannot fail; accepted: 0 < value < 1")
        if not isinstance(self.why, str) or not self.why.strip():
            raise InvalidInputError("a tolerance needs a one-line justification (why=...)")
        object.__setattr__(self, "value", float(self.value))

    def band(self, thesis: float, se: float | None = None) -> float:
        """Largest accepted ``|ours - thesis|``.

        Parameters
        ----------
        thesis : float
            The thesis number.
        se : float or None
            Standard error of ours (required for kind ``se``; optional for ``printed``).

        Returns
        -------
        float
            The half-width of the accepted band (NaN for kind ``se`` without a finite ``se``).
        """
        if self.kind == "relative":
            return self.value * abs(float(thesis))
        if self.kind == "absolute":
            return self.value
        has_se = se is not None and _finite(se) and float(se) >= 0
        if self.kind == "se":
            return self.value * float(se) if has_se else math.nan
        return self.value / 2 + (2 * float(se) if has_se else 0.0)

    def describe(self, se: float | None = None) -> str:
        """Short text of the rule, e.g. ``"±5 %"``, ``"±3 SE"``, ``"printed ±0.005"``."""
        if self.kind == "relative":
            return f"±{self.value * 100:.3g} %"
        if self.kind == "absolute":
            return f"±{self.value:.3g}"
        if self.kind == "se":
            return f"±{self.value:.3g} SE"
        extra = " + 2 SE" if se is not None and _finite(se) else ""
        return f"printed ±{self.value / 2:.3g}{extra}"

    def to_dict(self) -> dict:
        """``{kind, value, why}`` (for ``summary.json``)."""
        return {"kind": self.kind, "value": self.value, "why": self.why}


def printed_step(printed: str | float | int) -> float:
    """The step of a number as the thesis prints it: ``"0.12"`` -> 0.01, ``"8.9"`` -> 0.1,
    ``"44"`` -> 1, ``"1.5e-3"`` -> 1e-4.

    Parameters
    ----------
    printed : str
        The number exactly as printed (a float loses trailing zeros: pass the text).

    Raises
    ------
    InvalidInputError
        If ``printed`` is not a number.
    """
    try:
        d = Decimal(str(printed).strip())
    except InvalidOperation:
        raise InvalidInputError(f"not a printed number: {printed!r}") from None
    if not d.is_finite():
        raise InvalidInputError(f"not a finite printed number: {printed!r}")
    return float(Decimal(1).scaleb(d.as_tuple().exponent))


@dataclass(frozen=True)
class Comparison:
    """One declared row of a thesis-vs-this-run table (no verdict: see
    :func:`hmas.report.verdicts.evaluate`).

    Attributes
    ----------
    quantity : str
        What is compared.
    source : str
        Where the thesis states it: ``"Table 2.1"``, ``"Fig. 3.2"``, ``"§5.4.4 p. 97"``.
    thesis : Any
        The thesis number (kind ``number``: a finite real), or text for claims.
    ours : Any
        Ours, read from the stored results (None/NaN when the run did not produce it).
    unit : str
        Unit of ``thesis`` and ``ours``.
    kind : str
        One of :data:`KINDS`.
    tolerance : Tolerance or None
        Required for kind ``number``.
    se : float or None
        Standard error of ``ours`` measured by the run (for ``se``/``printed`` tolerances).
    counted : bool
        Whether the verdict counts in the totals; forced False for :data:`UNCOUNTED_KINDS`.
        A ``number`` row may be declared uncounted (then shown with its verdict only).
    test : ClaimTest or None
        The test deciding a ``claim`` row (None: the claim is not run).
    reason : str
        Why it differs / why not run / why by construction (required for the last two).
    note : str
        Free remark shown in the table.
    errata : str
        Anchor in ``docs/errata.md`` (``"slug"``, ``"#slug"`` or ``"errata.md#slug"``;
        stored as ``"errata.md#slug"``).
    precision : int or None
        Decimals printed for ``thesis`` and ``ours``.
    key : str
        Where ``ours`` is in ``results.json`` (e.g. ``"traj1.ep_mean_cm"``), for the reader.
    exact_match_why : str
        For a counted row whose ``ours`` may legitimately equal ``thesis`` exactly (an integer
        count, a discrete outcome): why that is not an echo of a configured value.
    """

    quantity: str
    source: str
    thesis: Any
    ours: Any
    unit: str = ""
    kind: str = "number"
    tolerance: Tolerance | None = None
    se: float | None = None
    counted: bool = True
    test: ClaimTest | None = None
    reason: str = ""
    note: str = ""
    errata: str = ""
    precision: int | None = None
    key: str = ""
    exact_match_why: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.quantity, str) or not self.quantity.strip():
            raise InvalidInputError("a comparison row needs a quantity (non-empty text)")
        if not isinstance(self.source, str):
            raise InvalidInputError(f"source must be text, got {type(self.source).__name__}")
        if self.kind not in KINDS:
            raise InvalidInputError(f"row {self.quantity!r}: kind {self.kind!r} is not one of "
                                    f"{', '.join(KINDS)}")
        if self.kind in UNCOUNTED_KINDS:
            object.__setattr__(self, "counted", False)
        if self.kind == "number":
            if not isinstance(self.tolerance, Tolerance):
                raise InvalidInputError(f"number row {self.quantity!r} needs a Tolerance")
            if not _finite(self.thesis):
                raise InvalidInputError(f"number row {self.quantity!r}: thesis must be a finite "
                                        f"number, got {self.thesis!r} (use info() or claim())")
            if self.tolerance.kind == "relative" and float(self.thesis) == 0:
                raise InvalidInputError(f"row {self.quantity!r}: a relative tolerance around a "
                                        "thesis value of 0 is empty; use absolute or se")
        elif self.tolerance is not None and not isinstance(self.tolerance, Tolerance):
            raise InvalidInputError(f"row {self.quantity!r}: tolerance must be a Tolerance")
        if self.test is not None and not isinstance(self.test, ClaimTest):
            raise InvalidInputError(f"row {self.quantity!r}: test must be a ClaimTest")
        if self.kind in ("by_construction", "not_run") and not str(self.reason).strip():
            raise InvalidInputError(f"{self.kind} row {self.quantity!r} needs a reason")
        if self.se is not None and _is_real(self.se):
            object.__setattr__(self, "se", float(self.se))
        elif self.se is not None:
            raise InvalidInputError(f"row {self.quantity!r}: se must be a number or None")
        if self.precision is not None and (not isinstance(self.precision, int)
                                           or isinstance(self.precision, bool)
                                           or not 0 <= self.precision <= 12):
            raise InvalidInputError(f"row {self.quantity!r}: precision must be an int in "
                                    f"0..12 or None, got {self.precision!r}")
        if self.errata:
            slug = str(self.errata)
            for prefix in ("errata.md#", "docs/errata.md#", "#"):
                if slug.startswith(prefix):
                    slug = slug[len(prefix):]
                    break
            if not _ANCHOR.match(slug):
                raise InvalidInputError(f"row {self.quantity!r}: errata anchor {self.errata!r} "
                                        "is not 'errata.md#<lowercase-hyphen-slug>'")
            object.__setattr__(self, "errata", f"errata.md#{slug}")

    @property
    def errata_slug(self) -> str:
        """The anchor without ``errata.md#`` ("" if none)."""
        return self.errata.split("#", 1)[1] if self.errata else ""


def number(quantity: str, source: str, thesis: float, ours: Any, tolerance: Tolerance, *,
           unit: str = "", se: float | None = None, counted: bool = True, reason: str = "",
           note: str = "", errata: str = "", precision: int | None = None, key: str = "",
           exact_match_why: str = "") -> Comparison:
    """A thesis number beside ours, compared within ``tolerance``.

    ``reason`` explains a difference that is expected (e.g. a thesis erratum); it is shown
    when the verdict is ``differs``.
    """
    return Comparison(quantity, source, thesis, ours, unit, "number", tolerance, se, counted,
                      None, reason, note, errata, precision, key, exact_match_why)


def printed(quantity: str, source: str, text: str, ours: Any, why: str = "",
            **kw: Any) -> Comparison:
    """:func:`number` for a thesis number printed as ``text`` (e.g. ``"0.755e3"``), compared at
    its printed precision (:func:`printed_step`); ``why`` justifies the band (default
    ``"printed as <text>"``); the keywords of :func:`number` pass through."""
    tol = Tolerance("printed", printed_step(text), why or f"printed as {text}")  # checks text
    return number(quantity, source, float(text), ours, tol, **kw)


def claim(quantity: str, source: str, thesis: Any, ours: Any, test: ClaimTest | None, *,
          unit: str = "", counted: bool = True, reason: str = "", note: str = "",
          errata: str = "", precision: int | None = None, key: str = "") -> Comparison:
    """A qualitative thesis claim decided by ``test`` (None: not run, say why in ``reason``).

    ``thesis`` is the claim as the thesis states it; ``ours`` what this run shows (e.g. the
    two means), for the reader only: the verdict comes from ``test``.
    """
    return Comparison(quantity, source, thesis, ours, unit, "claim", None, None, counted, test,
                      reason, note, errata, precision, key)


def by_construction(quantity: str, source: str, thesis: Any, ours: Any, why: str, *,
                    unit: str = "", note: str = "", errata: str = "",
                    precision: int | None = None, key: str = "") -> Comparison:
    """A value equal to the thesis because the run was configured or tuned from it (never
    counted); ``why`` says how."""
    return Comparison(quantity, source, thesis, ours, unit, "by_construction", None, None,
                      False, None, why, note, errata, precision, key)


def info(quantity: str, source: str, thesis: Any, ours: Any, *, unit: str = "",
         note: str = "", reason: str = "", errata: str = "", precision: int | None = None,
         key: str = "") -> Comparison:
    """A value shown for context (no thesis counterpart, or not comparable); never counted."""
    return Comparison(quantity, source, thesis, ours, unit, "info", None, None, False, None,
                      reason, note, errata, precision, key)


def not_run(quantity: str, source: str, thesis: Any, why: str, *, unit: str = "",
            note: str = "", errata: str = "", precision: int | None = None,
            key: str = "") -> Comparison:
    """A row this run did not produce; ``why`` says why (never counted)."""
    return Comparison(quantity, source, thesis, None, unit, "not_run", None, None, False, None,
                      why, note, errata, precision, key)


@dataclass
class Section:
    """What an experiment's ``report(results, out)`` returns: one report section.

    Attributes
    ----------
    experiment : str
        Registered experiment name.
    title : str
        Section title.
    rows : list of Comparison
        The declared rows (the report still accepts legacy ``hmas.report.types.Row`` rows
        while experiments convert).
    figures : list of Path
        Figure files (relative to the experiment folder, or absolute).
    text : str
        Introductory text (Markdown: ``**bold**``, ``*italic*``, `` `code` ``, links).
    params : dict
        Extra parameters to list (beyond ``meta.json``'s configuration).
    """

    experiment: str
    title: str
    rows: list = field(default_factory=list)
    figures: list[Path] = field(default_factory=list)
    text: str = ""
    params: dict = field(default_factory=dict)
