"""The ground-contact rule of hmas: one rule for every quadrotor plant and every closed loop.

The ground, and the landing platform's deck on it, is the plane ``z = 0`` (the platform is a
point on the ground, as in the thesis' (5.5)). After every plant step the engine calls
:meth:`GroundContact.apply` on the 13-state ``[p, v, q, ω]`` (world z up, quaternion
scalar-first):

1. the vehicle is *airborne* once it has been above ``airborne_altitude`` [m];
2. when ``z <= 0``: the first contact after being airborne is the **touchdown** (time, vertical
   speed at contact, horizontal offset and distance to the platform centre); the vehicle does
   not penetrate the ground (``z = 0``); while it is not climbing (``v_z <= 0``) it rests:
   velocity and body rates zero, attitude levelled keeping its yaw;
3. after a touchdown on the platform's deck (anywhere with ``deck_half_size = None``: the
   platform as a point on the ground, as in (5.5); within ``deck_half_size`` of its centre
   along x and y otherwise) the vehicle is carried by the platform, keeping its offset to the
   centre; off the deck it stays where it landed.

The contact flag and the touchdown are also written to the engine's signals
(``signals["contact"]``, ``signals["touchdown"]``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hmas.errors import InvalidConfigError, InvalidInputError

__all__ = ["GroundContact", "Touchdown", "level_keep_yaw"]


def level_keep_yaw(q: np.ndarray) -> np.ndarray:
    """The level attitude with the yaw of ``q`` (4,) ``[w, x, y, z]`` (identity if undefined)."""
    qw, qz = float(q[0]), float(q[3])
    n = np.hypot(qw, qz)
    return np.array([qw / n, 0.0, 0.0, qz / n]) if n > 1e-9 else np.array([1.0, 0.0, 0.0, 0.0])


class Touchdown(dict):
    """The first ground contact after take-off: keys ``t`` [s], ``xy_error`` [m] (horizontal
    distance to the platform centre), ``vz`` [m/s] (vertical speed at contact, before the rule
    stops the vehicle), ``offset`` (2,) [m] (UAV minus platform, horizontal)."""


class GroundContact:
    """The ground plane ``z = 0`` carrying a platform (see the module docstring).

    Parameters
    ----------
    platform : callable, optional
        ``platform(t) -> (3,)`` position [m] of the platform centre at time ``t`` [s]; None: a
        fixed platform at the origin.
    airborne_altitude : float
        [m] height above which the vehicle counts as having taken off (a contact before that
        is not a touchdown).
    deck_half_size : float, optional
        [m] half side of the square deck centred on the platform; None: the platform carries
        the vehicle wherever it touches down.

    Attributes
    ----------
    airborne : bool
    touchdown : Touchdown or None
    in_contact : bool
        On the ground after the last step.
    """

    def __init__(self, platform: Callable[[float], np.ndarray] | None = None,
                 airborne_altitude: float = 0.3, deck_half_size: float | None = None) -> None:
        if platform is not None and not callable(platform):
            raise InvalidInputError("GroundContact.platform must be callable t -> (3,) position")
        if not (np.isfinite(airborne_altitude) and airborne_altitude > 0):
            raise InvalidConfigError(
                f"airborne_altitude must be a finite height > 0 [m], got {airborne_altitude}")
        if deck_half_size is not None and not (np.isfinite(deck_half_size)
                                               and deck_half_size > 0):
            raise InvalidConfigError(
                f"deck_half_size must be None or a finite size > 0 [m], got {deck_half_size}")
        self.platform = platform
        self.airborne_altitude = float(airborne_altitude)
        self.deck_half_size = None if deck_half_size is None else float(deck_half_size)
        self.reset()

    def reset(self) -> None:
        """Forget the take-off and the touchdown."""
        self.airborne = False
        self.touchdown: Touchdown | None = None
        self.in_contact = False

    def _platform_xy(self, t: float) -> np.ndarray:
        if self.platform is None:
            return np.zeros(2)
        return np.asarray(self.platform(t), dtype=float)[:2]

    def apply(self, t: float, x: np.ndarray, signals: dict | None = None) -> np.ndarray:
        """Apply the rule to the state ``x`` (13,) reached at time ``t`` [s]; modifies and
        returns ``x``."""
        if x[2] > self.airborne_altitude:
            self.airborne = True
        self.in_contact = bool(x[2] <= 0.0)
        if self.in_contact:
            pxy = self._platform_xy(t)
            if self.airborne and self.touchdown is None:
                d = x[0:2] - pxy
                on = self.deck_half_size is None or bool(np.all(np.abs(d) <= self.deck_half_size))
                self.touchdown = Touchdown(t=t, xy_error=float(np.linalg.norm(d)),
                                           vz=float(x[5]), offset=d, on_platform=on)
            x[2] = 0.0
            if x[5] <= 0:
                x[3:6] = 0.0
                x[10:13] = 0.0
                x[6:10] = level_keep_yaw(x[6:10])
            if self.touchdown is not None and self.touchdown["on_platform"]:
                x[0:2] = pxy + self.touchdown["offset"]
        if signals is not None:
            signals["contact"] = self.in_contact
            signals["touchdown"] = self.touchdown
        return x
