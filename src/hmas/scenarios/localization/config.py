"""Configuration of the ``localization`` experiment and the thesis setup it reproduces (§3.5).

:class:`LocalizationConfig` is the ``[localization]`` table of ``hmas reproduce --config``; its
``active_sensing`` entry is the ``[localization.active_sensing]`` table, checked as an
:class:`ActiveSensingSettings`. Both are checked by :func:`hmas.scenarios.config.from_mapping`.
"""

from __future__ import annotations

from dataclasses import dataclass

from hmas.control.active_sensing import REWARDS
from hmas.errors import InvalidConfigError
from hmas.geometry import NOISE_MODELS
from hmas.scenarios.config import MAX_RUNS, from_mapping, setting, to_dict

__all__ = ["SCENARIOS", "TARGET", "STREAM", "ActiveSensingSettings", "LocalizationConfig",
           "QUICK"]

SCENARIOS: dict[str, tuple[tuple[float, float, float], ...]] = {
    "S_a": ((-15.0, 0.0, 0.0), (-15.0, 3.0, 0.0), (-15.0, 0.0, -1.0)),
    "S_b": ((0.0, 15.0, 0.0), (-15.0, -1.0, 0.0), (-15.0, 0.0, 0.0)),
    "S_c": ((0.0, 15.0, 0.0), (-15.0, 3.0, 0.0), (0.0, 0.0, 15.0)),
}
"""Seeker positions [m] of Fig. 3.2 (a)-(c), reconstructed: the printed coordinates were garbled
(``docs/errata.md#seeker-positions-reconstructed``)."""

TARGET = (0.0, 0.0, 0.0)
"""True target [m] (Fig. 3.2: the origin)."""

STREAM = 3
"""``derive_seed`` stream of this experiment (keeps its draws apart from other experiments)."""

_POS = dict(minimum=0.0, exclusive_minimum=True)


@dataclass(frozen=True)
class ActiveSensingSettings:
    """``[localization.active_sensing]``: the §3.5.3 closed loop from S_a."""

    gain: float = setting(0.002, **_POS, doc="k of (3.21) [-]")
    period: float = setting(0.1, **_POS, doc="sampling period T [s]")
    duration: float = setting(30.0, **_POS, doc="simulated time [s]")
    reward: str = setting("det", choices=REWARDS, doc="reward of §3.4")

    def check(self) -> None:
        """At least one control step: ``duration >= period``."""
        if self.duration < self.period:
            raise InvalidConfigError(
                f"localization.active_sensing.duration: got {self.duration!r} with period = "
                f"{self.period!r}; accepted: duration >= period (at least one control step)")


@dataclass(frozen=True)
class LocalizationConfig:
    """``[localization]``: the §3.5.1-3.5.2 Monte Carlo validation and the active-sensing run."""

    runs: int = setting(1000, minimum=2, maximum=MAX_RUNS,
                        doc="Monte Carlo trials per scenario, thesis N = 1000; "
                            "(3.27) needs N - 1 >= 1")
    sigma_deg: float = setting(1.0, **_POS, maximum=180.0,
                               doc="bearing noise standard deviation [deg]")
    eps: float = setting(1e-4, **_POS, doc="Algorithm 1 stopping threshold [m]")
    max_iter: int = setting(50, minimum=1, doc="Algorithm 1 iteration cap")
    noise_model: str = setting("exp", choices=NOISE_MODELS, doc="bearing perturbation (3.3)")
    active_sensing: dict = setting(to_dict(ActiveSensingSettings()),
                                   doc="the [localization.active_sensing] table")

    @property
    def active(self) -> ActiveSensingSettings:
        """The checked ``active_sensing`` table."""
        return from_mapping(ActiveSensingSettings, self.active_sensing,
                            "localization.active_sensing")

    def check(self) -> None:
        """Checks the ``active_sensing`` table (keys, types, ranges, duration >= period)."""
        self.active  # noqa: B018 - raises InvalidConfigError


QUICK = {"runs": 200}
"""``--quick`` overrides."""
