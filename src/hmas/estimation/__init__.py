"""Estimation: bearing-only target localization (IWLS, covariance), landing decoder and KF.

"""

from hmas.estimation.landing import RelativeKF, RelativeKFParams, decode_relative_position
from hmas.estimation.localization import (
    STATUS,
    BatchLocalizationResult,
    LocalizationResult,
    covariance_ellipsoid,
    localize,
    localize_batch,
    reward_J,
    theoretical_covariance,
    theta_M,
)

__all__ = [
    "RelativeKF",
    "RelativeKFParams",
    "STATUS",
    "BatchLocalizationResult",
    "decode_relative_position",
    "LocalizationResult",
    "covariance_ellipsoid",
    "localize",
    "localize_batch",
    "reward_J",
    "theoretical_covariance",
    "theta_M",
]
