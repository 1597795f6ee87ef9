"""Actuation classification of §1 (Table 1.1; docs/errata.md#actuation-classes).

The allocation matrix ``F = [F_1; F_2] ∈ R^{6×m}`` maps inputs to body force and torque
(1.3). With ``r = rank F`` and nullity ``m - r``:

* ``r < 6``: under-actuated (e.g. the coplanar quadrotor, ``r = 4``);
* ``r = 6`` and nullity 0: fully actuated (e.g. a tilted hexarotor);
* ``r = 6`` and nullity >= 1: over-actuated (redundant inputs). Table 1.1 prints the
  condition as ``null F > 1``; we use ``>= 1`` (any redundancy), which is what the word
  means in Michieletto et al. 2018. The tilting quadrotor has ``r = 4`` at a *fixed* tilt,
  but its allocation changes with the tilt angles (see ``hmas.models`` allocation analysis).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hmas.errors import InvalidInputError

__all__ = ["ActuationClass", "classify_actuation"]


@dataclass(frozen=True)
class ActuationClass:
    """Rank, nullity and class of an allocation matrix."""

    rank: int
    nullity: int
    label: str  # "under-actuated" | "fully-actuated" | "over-actuated"
    smallest_singular_value: float


def classify_actuation(F, rtol: float = 1e-9) -> ActuationClass:
    """Classify an allocation matrix ``F`` (6 x m).

    Parameters
    ----------
    F : array_like, shape (6, m)
    rtol : float
        Singular values below ``rtol · σ_max`` count as zero.
    """
    F = np.asarray(F, dtype=float)
    if F.ndim != 2 or F.shape[0] != 6:
        raise InvalidInputError(f"allocation matrix must be 6 x m, got shape {F.shape}")
    if not np.all(np.isfinite(F)):
        raise InvalidInputError("allocation matrix contains NaN or inf")
    s = np.linalg.svd(F, compute_uv=False)
    r = int(np.sum(s > rtol * (s[0] if s.size else 0.0))) if s.size and s[0] > 0 else 0
    nullity = F.shape[1] - r
    if r < 6:
        label = "under-actuated"
    elif nullity == 0:
        label = "fully-actuated"
    else:
        label = "over-actuated"
    smin = float(s[5]) if s.size >= 6 else 0.0
    return ActuationClass(r, nullity, label, smin)
