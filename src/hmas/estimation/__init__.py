"""Estimation: bearing-only target localization (IWLS, covariance), landing decoder and KF.

Only the NumPy/SciPy-based parts are re-exported here; import the landing estimators from
:mod:`hmas.estimation.landing`.
"""

from hmas.estimation.localization import (
    STATUS,
    BatchLocalizationResult,
    LocalizationResult,
    localize,
    localize_batch,
    reward_J,
    theoretical_covariance,
    theta_M,
)

__all__ = [
    "STATUS",
    "BatchLocalizationResult",
    "LocalizationResult",
    "localize",
    "localize_batch",
    "reward_J",
    "theoretical_covariance",
    "theta_M",
]
