"""Gymnasium and PettingZoo environments on the closed-loop engine (``pip install "hmas[envs]"``).

* ``hmas/BearingLanding-v0`` (:class:`~hmas.envs.landing.BearingLandingEnv`, Gymnasium): land
  a quadrotor on a moving platform from a measured bearing, an altitude and an attitude
  estimate (thesis ch. 5); the action is a normalised collective thrust and body rates. The
  hmas NMPC (:class:`~hmas.envs.landing.NMPCLandingPolicy`) is the reference policy.
* :class:`~hmas.envs.formation.BearingFormationEnv` (PettingZoo ``ParallelEnv``): one agent per
  robot of a heterogeneous bearing formation (thesis ch. 2), each with the action space of
  its actuation class and its own noisy bearings as observation; the SA law
  (:class:`~hmas.envs.formation.SAFormationPolicy`) is the reference policy.

Importing :mod:`hmas.envs` registers ``hmas/BearingLanding-v0`` with Gymnasium when Gymnasium
is installed (``gymnasium.make("hmas/BearingLanding-v0")``, or without the import:
``gymnasium.make("hmas.envs:hmas/BearingLanding-v0")``). The environment classes are loaded on
first access; without Gymnasium or PettingZoo that access raises
:class:`~hmas.errors.BackendUnavailableError` with the install hint.

Both environments step :class:`hmas.sim.engine.Simulation` one control period at a time
(:meth:`~hmas.sim.engine.Simulation.tick`); there is no batched engine path yet, so there is
no vectorised environment beyond Gymnasium's generic ``SyncVectorEnv``/``AsyncVectorEnv``.
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import Any

from hmas.errors import BackendUnavailableError

__all__ = [
    "LANDING_ENV_ID",
    "CachedStage",
    "INSTALL_HINT",
    "BearingLandingEnv",
    "NMPCLandingPolicy",
    "BearingFormationEnv",
    "SAFormationPolicy",
    "register_envs",
    "require_backend",
]

LANDING_ENV_ID = "hmas/BearingLanding-v0"
"""Gymnasium id of :class:`~hmas.envs.landing.BearingLandingEnv`."""

INSTALL_HINT = 'pip install "hmas[envs]"'
"""How to install the optional dependencies of :mod:`hmas.envs`."""

_LAZY = {"BearingLandingEnv": "landing", "NMPCLandingPolicy": "landing",
         "BearingFormationEnv": "formation", "SAFormationPolicy": "formation"}


def require_backend(package: str) -> Any:
    """Import the optional ``package`` (``"gymnasium"`` or ``"pettingzoo"``).

    Raises
    ------
    BackendUnavailableError
        When it is not installed, with the install hint.
    """
    try:
        return importlib.import_module(package)
    except ImportError as err:
        raise BackendUnavailableError(
            f"hmas.envs needs the optional package {package!r}, which is not installed: "
            f"{INSTALL_HINT}") from err


def register_envs() -> bool:
    """Register ``hmas/BearingLanding-v0`` with Gymnasium (idempotent).

    Returns False (and registers nothing) when Gymnasium is not installed.
    """
    if importlib.util.find_spec("gymnasium") is None:
        return False
    import gymnasium

    if LANDING_ENV_ID not in gymnasium.registry:
        gymnasium.register(id=LANDING_ENV_ID, entry_point="hmas.envs.landing:BearingLandingEnv",
                           disable_env_checker=False)
    return True


class CachedStage:
    """An engine stage (:class:`hmas.sim.engine.Stage`) measured at most once per time.

    An environment reads its observation at the end of a step, at the time the engine's next
    tick samples its stages again; the tick then reuses the same sample (one noise draw, as in
    the library's own loops).

    Parameters
    ----------
    name : str
        Signal name.
    period : float
        [s].
    fn : callable
        ``fn(t, x, signals) -> value``.
    """

    def __init__(self, name: str, period: float, fn: Any) -> None:
        self.name, self.period, self._fn = name, period, fn
        self._t: float | None = None
        self._v: Any = None

    def measure(self, t: float, x: Any, signals: dict) -> Any:
        """``fn(t, x, signals)``, or the value already measured at ``t``."""
        if self._t is None or t != self._t:
            self._t, self._v = t, self._fn(t, x, signals)
        return self._v


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        mod = importlib.import_module(f"hmas.envs.{_LAZY[name]}")
        return getattr(mod, name)
    raise AttributeError(f"module 'hmas.envs' has no attribute {name!r}")


register_envs()
