"""Statistics of Monte Carlo runs: metric columns, a ratio of means with its standard error,
and the tests that decide a claim on paired or single samples.

Everything here works on plain numbers (lists of per-run metric dicts as a campaign returns
them, or arrays) and imports nothing from hmas but :mod:`hmas.errors`; :mod:`scipy.stats` is
imported by the tests that need it, on first use.

* :func:`as_floats`, :func:`column`, :func:`finite_stat`: per-run values as a float array
  (a missing value or a failed run's ``None`` as NaN) and a statistic of the finite ones;
* :func:`ratio_se`: ``mean(a) / mean(b)`` of paired runs and its delta-method standard error;
* :func:`paired_test`, :func:`one_sample_test` returning a :class:`ClaimTest`: Wilcoxon
  signed-rank, paired bootstrap, one-sample t, and equivalence (TOST) tests.

Example
-------
>>> runs = [{"t_s": 2.0}, {"t_s": None}, None, {"t_s": 4.0}]
>>> column([m for m in runs if m is not None], "t_s").tolist()
[2.0, nan, 4.0]
>>> finite_stat(np.nanmean, column([m for m in runs if m], "t_s"))
3.0
>>> r, se = ratio_se([2.0, 4.0, 6.0], [1.0, 2.0, 2.0])
>>> round(r, 3)
2.4
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from numbers import Real
from typing import Any

import numpy as np

from hmas.errors import InvalidInputError

__all__ = ["ClaimTest", "as_floats", "column", "finite_stat", "is_finite", "is_real",
           "one_sample_test", "paired_test", "ratio_se"]


def is_real(v: Any) -> bool:
    """True for a real number (Python or numpy; bools are not numbers here)."""
    return isinstance(v, (Real, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def is_finite(v: Any) -> bool:
    """True for a finite real number (:func:`is_real` and not NaN/±inf)."""
    return is_real(v) and math.isfinite(float(v))


def as_floats(values: Iterable[Any]) -> np.ndarray:
    """``values`` as a float array of shape (n,), ``None`` entries as NaN."""
    return np.array([np.nan if x is None else x for x in values], dtype=float)


def column(metrics: Sequence[Mapping[str, Any]], key: str) -> np.ndarray:
    """The value of ``key`` in each run's metrics, shape (n,); NaN where it is missing or
    None (e.g. an unsettled run). Pass only the runs that returned metrics."""
    return as_floats(m.get(key) for m in metrics)


def finite_stat(f: Callable[[np.ndarray], Any], values: np.ndarray) -> float | None:
    """``float(f(values))`` (``f`` a NaN-ignoring statistic such as :func:`numpy.nanmean`), or
    None when no value is finite."""
    return float(f(values)) if np.isfinite(values).any() else None


def ratio_se(a: Iterable[Any], b: Iterable[Any]) -> tuple[float | None, float | None]:
    """Ratio of means of paired samples and its delta-method standard error.

    Parameters
    ----------
    a, b : iterable of float or None, length N
        Paired per-run values (run ``i`` of ``a`` and of ``b`` share a seed); ``None`` and
        non-finite values drop their pair.

    Returns
    -------
    ratio, se : float or None
        ``mean(a) / mean(b)`` over the pairs where both are finite and
        ``sqrt(r² (Var a / ma² + Var b / mb² - 2 Cov(a, b) / (ma mb)) / n)``
        (sample (co)variances, ``ddof = 1``); ``(None, None)`` with fewer than two pairs.
    """
    a, b = as_floats(a), as_floats(b)
    ok = np.isfinite(a) & np.isfinite(b)
    n = int(ok.sum())
    if n < 2:
        return None, None
    ma, mb = a[ok].mean(), b[ok].mean()
    C = np.cov(a[ok], b[ok], ddof=1)
    var = (C[0, 0] / ma**2 + C[1, 1] / mb**2 - 2 * C[0, 1] / (ma * mb)) * (ma / mb) ** 2 / n
    return float(ma / mb), float(math.sqrt(max(var, 0.0)))


@dataclass(frozen=True)
class ClaimTest:
    """The outcome of a statistical test of a thesis claim.

    Attributes
    ----------
    name : str
        The test, e.g. ``"Wilcoxon signed-rank (paired)"`` or ``"paired bootstrap CI"``.
    n : int
        Number of (pairs of) runs used.
    statistic : float or None
        Test statistic (Wilcoxon W+, mean difference, t), None if it could not be computed.
    p_value : float or None
        p-value for the claimed direction (small: evidence for the claim).
    p_opposite : float or None
        p-value for the opposite direction (small: evidence against the claim).
    alpha : float
        Significance level the claim is decided at.
    ci : tuple of float or None
        A confidence interval of the effect, when the test gives one (see ``detail``).
    detail : str
        Human-readable detail (effect size, dropped runs, the CI's level).
    """

    name: str
    n: int
    statistic: float | None
    p_value: float | None
    p_opposite: float | None
    alpha: float
    ci: tuple[float, float] | None = None
    detail: str = ""

    def __post_init__(self) -> None:
        if not is_finite(self.alpha) or not 0 < float(self.alpha) < 1:
            raise InvalidInputError(f"alpha must be in (0, 1), got {self.alpha!r}")
        for name in ("p_value", "p_opposite"):
            p = getattr(self, name)
            if p is not None and (not is_real(p) or not (0 <= float(p) <= 1)):
                raise InvalidInputError(f"{name} must be None or in [0, 1], got {p!r}")

    def to_dict(self) -> dict:
        """Plain JSON-able dict (for ``summary.json``)."""
        return {"name": self.name, "n": int(self.n),
                "statistic": None if self.statistic is None else float(self.statistic),
                "p_value": None if self.p_value is None else float(self.p_value),
                "p_opposite": None if self.p_opposite is None else float(self.p_opposite),
                "alpha": float(self.alpha),
                "ci": None if self.ci is None else [float(self.ci[0]), float(self.ci[1])],
                "detail": self.detail}

    @classmethod
    def from_dict(cls, d: dict | None) -> ClaimTest | None:
        """The test stored by :meth:`to_dict` (None for None or an empty dict)."""
        return cls(**{**d, "ci": None if d.get("ci") is None else tuple(d["ci"])}) if d else None

    def describe(self) -> str:
        """One line: test, N, statistic, p-values (and CI)."""
        def g(v: float | None) -> str:
            return "–" if v is None else f"{v:.3g}"
        s = (f"{self.name}, N = {self.n}, statistic {g(self.statistic)}, "
             f"p = {g(self.p_value)} (opposite {g(self.p_opposite)}), α = {self.alpha:g}")
        if self.ci is not None:
            s += f", CI [{self.ci[0]:.3g}, {self.ci[1]:.3g}]"
        if self.detail:
            s += f"; {self.detail}"
        return s


_CLAIMS = ("less", "greater")


def _paired_arrays(a: Any, b: Any) -> tuple[np.ndarray, np.ndarray, int]:
    a = np.asarray(a, dtype=float).ravel()
    b = np.asarray(b, dtype=float).ravel()
    if a.shape != b.shape:
        raise InvalidInputError(f"paired samples must have the same length, got {a.size} "
                                f"and {b.size}")
    ok = np.isfinite(a) & np.isfinite(b)
    return a[ok], b[ok], int(a.size - ok.sum())


def _wilcoxon_p(d: np.ndarray, alternative: str) -> tuple[float, float]:
    from scipy import stats  # imported on first use (it is slow to import)

    res = stats.wilcoxon(d, alternative=alternative, zero_method="wilcox")
    return float(res.statistic), float(res.pvalue)


def paired_test(a: Any, b: Any, claim: str = "less", alpha: float = 0.05,
                method: str = "wilcoxon", n_boot: int = 10000,
                rng: np.random.Generator | int | None = None,
                labels: tuple[str, str] = ("a", "b")) -> ClaimTest:
    """Test the claim that ``a`` is less (or greater) than ``b``, runs paired by seed.

    Parameters
    ----------
    a, b : array_like, shape (N,)
        Paired samples (run ``i`` of ``a`` and of ``b`` share a seed). Pairs where either is
        NaN/inf are dropped (counted in ``detail``).
    claim : {"less", "greater"}
        ``"less"``: the claim is ``a < b`` (e.g. SA energy < MA energy).
    alpha : float
        Significance level.
    method : {"wilcoxon", "bootstrap"}
        ``"wilcoxon"``: :func:`scipy.stats.wilcoxon` on ``d = a - b`` (one-sided each way;
        zero differences dropped). ``"bootstrap"``: ``n_boot`` resamples of the pairs; the
        statistic is the mean of ``d``; ``p_value`` is the bootstrap fraction of means on the
        wrong side of zero, ``p_opposite`` the fraction on the claimed side (each with the
        +1 correction); ``ci`` is the percentile interval at level ``1 - 2 alpha``, whose
        end on the claimed side is the one-sided ``1 - alpha`` bound, so the claim holds
        exactly when that interval excludes zero on the claimed side.
    n_boot : int
        Bootstrap resamples.
    rng : numpy.random.Generator, int or None
        Bootstrap randomness; None uses a fixed seed (0) so a report is reproducible.
    labels : tuple of str
        Names of ``a`` and ``b`` in ``detail`` (e.g. ``("SA", "MA")``).

    Returns
    -------
    ClaimTest
        With ``p_value`` None when there are too few pairs for the test (fewer than 1 nonzero
        difference for Wilcoxon, fewer than 2 pairs for the bootstrap): the claim is then
        inconclusive.

    Raises
    ------
    InvalidInputError
        Unknown claim or method, samples of different lengths, alpha outside (0, 1).
    """
    if claim not in _CLAIMS:
        raise InvalidInputError(f"claim {claim!r} is not one of {', '.join(_CLAIMS)}")
    if not is_finite(alpha) or not 0 < alpha < 1:
        raise InvalidInputError(f"alpha must be in (0, 1), got {alpha!r}")
    a, b, dropped = _paired_arrays(a, b)
    d = a - b
    n = int(d.size)
    if (not isinstance(labels, (tuple, list)) or len(labels) != 2
            or not all(isinstance(x, str) for x in labels)):
        raise InvalidInputError(f"labels must be two names, got {labels!r}")
    la, lb = labels
    what = f"{la} {'<' if claim == 'less' else '>'} {lb}"
    opposite = "greater" if claim == "less" else "less"
    extra = f"; {dropped} non-finite pair(s) dropped" if dropped else ""
    if method == "wilcoxon":
        name = "Wilcoxon signed-rank (paired)"
        nz = int(np.count_nonzero(d))
        med = float(np.median(d)) if n else math.nan
        det = f"claim {what}; median {la} - {lb} = {med:.4g}"
        det += (f"; {n - nz} zero difference(s) dropped" if n - nz else "") + extra
        if nz < 1:
            return ClaimTest(name, n, None, None, None, alpha, detail=det)
        stat, p = _wilcoxon_p(d, claim)
        _, p_opp = _wilcoxon_p(d, opposite)
        return ClaimTest(name, n, stat, p, p_opp, alpha, detail=det)
    if method == "bootstrap":
        name = "paired bootstrap of the mean difference"
        if not isinstance(n_boot, (int, np.integer)) or n_boot < 100:
            raise InvalidInputError(f"n_boot must be an integer >= 100, got {n_boot!r}")
        if n < 2:
            return ClaimTest(name, n, None if n == 0 else float(d.mean()), None, None, alpha,
                             detail=f"claim {what}; fewer than 2 pairs{extra}")
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(
            0 if rng is None else rng)
        idx = gen.integers(0, n, size=(int(n_boot), n))
        means = d[idx].mean(axis=1)
        if claim == "less":
            wrong, right = np.sum(means >= 0), np.sum(means <= 0)
        else:
            wrong, right = np.sum(means <= 0), np.sum(means >= 0)
        p = float((wrong + 1) / (n_boot + 1))
        p_opp = float((right + 1) / (n_boot + 1))
        lo, hi = np.quantile(means, [alpha, 1 - alpha])
        det = (f"claim {what}; mean {la} - {lb} = {d.mean():.4g}; "
               f"CI is the {100 * (1 - 2 * alpha):g} % "
               f"percentile interval (its {'upper' if claim == 'less' else 'lower'} end is the "
               f"one-sided {100 * (1 - alpha):g} % bound); {n_boot} resamples{extra}")
        return ClaimTest(name, n, float(d.mean()), p, p_opp, alpha, (float(lo), float(hi)), det)
    raise InvalidInputError(f"method {method!r} is not one of wilcoxon, bootstrap")


_ONE_CLAIMS = ("less", "greater", "two-sided-equal")


def one_sample_test(x: Any, value: float, claim: str = "less", alpha: float = 0.05,
                    method: str = "t", margin: float | None = None) -> ClaimTest:
    """Test a claim about the location of one sample against a number.

    Parameters
    ----------
    x : array_like, shape (N,)
        The sample (non-finite entries dropped, counted in ``detail``).
    value : float
        The number the claim compares with.
    claim : {"less", "greater", "two-sided-equal"}
        ``"less"``/``"greater"``: the location of ``x`` is below/above ``value``.
        ``"two-sided-equal"`` (alias ``"equal"``): the location is within ``± margin`` of
        ``value``, shown by two one-sided tests (TOST): ``p_value`` is the larger of the two
        one-sided p-values that the location is above ``value - margin`` and below
        ``value + margin``; ``p_opposite`` the smaller of the p-values that it is below
        ``value - margin`` or above ``value + margin``. Equality cannot be shown without a
        margin: a non-significant difference is not evidence of equality.
    alpha : float
        Significance level.
    method : {"t", "wilcoxon"}
        ``"t"``: one-sample t-test on the mean (:func:`scipy.stats.ttest_1samp`);
        ``"wilcoxon"``: signed-rank test on the median.
    margin : float or None
        Equivalence margin (required for ``"two-sided-equal"``, > 0).

    Returns
    -------
    ClaimTest
        ``p_value`` None when there are too few points (fewer than 2 for the t-test,
        no nonzero difference for Wilcoxon).

    Raises
    ------
    InvalidInputError
        Unknown claim or method, a missing/invalid margin, alpha outside (0, 1).
    """
    if claim == "equal":
        claim = "two-sided-equal"
    if claim not in _ONE_CLAIMS:
        raise InvalidInputError(f"claim {claim!r} is not one of {', '.join(_ONE_CLAIMS)}")
    if method not in ("t", "wilcoxon"):
        raise InvalidInputError(f"method {method!r} is not one of t, wilcoxon")
    if not is_finite(alpha) or not 0 < alpha < 1:
        raise InvalidInputError(f"alpha must be in (0, 1), got {alpha!r}")
    if not is_finite(value):
        raise InvalidInputError(f"value must be a finite number, got {value!r}")
    if claim == "two-sided-equal" and (margin is None or not is_finite(margin) or margin <= 0):
        raise InvalidInputError("claim 'two-sided-equal' needs margin > 0: equality can only "
                                "be shown within a stated margin")
    x = np.asarray(x, dtype=float).ravel()
    ok = np.isfinite(x)
    dropped = int(x.size - ok.sum())
    x = x[ok]
    n = int(x.size)
    extra = f"; {dropped} non-finite value(s) dropped" if dropped else ""
    loc = float(np.mean(x) if method == "t" else np.median(x)) if n else math.nan
    name = ("one-sample t-test" if method == "t" else "Wilcoxon signed-rank (one sample)")
    if claim == "two-sided-equal":
        name += " (TOST)"

    from scipy import stats  # imported on first use (it is slow to import)

    def one(shift: float, alt: str) -> tuple[float, float] | None:
        d = x - shift
        if method == "t":
            if n < 2 or np.all(d == d[0]):
                return None
            r = stats.ttest_1samp(d, 0.0, alternative=alt)
        else:
            if np.count_nonzero(d) < 1:
                return None
            r = stats.wilcoxon(d, alternative=alt, zero_method="wilcox")
        return float(r.statistic), float(r.pvalue)

    what = {"less": f"location < {value:g}", "greater": f"location > {value:g}",
            "two-sided-equal": f"|location - {value:g}| < {margin:g}" if margin else ""}[claim]
    det = f"claim {what}; {'mean' if method == 't' else 'median'} = {loc:.4g}{extra}"
    if claim in ("less", "greater"):
        opposite = "greater" if claim == "less" else "less"
        r1, r2 = one(value, claim), one(value, opposite)
        if r1 is None or r2 is None:
            return ClaimTest(name, n, None, None, None, alpha, detail=det + "; too few points")
        return ClaimTest(name, n, r1[0], r1[1], r2[1], alpha, detail=det)
    m = float(margin)  # type: ignore[arg-type]
    above_lo, below_hi = one(value - m, "greater"), one(value + m, "less")
    below_lo, above_hi = one(value - m, "less"), one(value + m, "greater")
    if None in (above_lo, below_hi, below_lo, above_hi):
        return ClaimTest(name, n, None, None, None, alpha, detail=det + "; too few points")
    p = max(above_lo[1], below_hi[1])  # type: ignore[index]
    p_opp = min(below_lo[1], above_hi[1])  # type: ignore[index]
    return ClaimTest(name, n, None, p, p_opp, alpha, detail=det)
