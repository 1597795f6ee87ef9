"""``hmas/BearingLanding-v0``: land a quadrotor on a moving platform from bearing + altitude.

The Gymnasium face of the landing closed loop of thesis ch. 5
(:mod:`hmas.sim.systems.landing`). One :meth:`BearingLandingEnv.step` is one controller period
``Ts`` (30 ms) of a :class:`hmas.sim.engine.Simulation` (``Ts / plant_dt`` engine ticks); the
policy takes the place of the NMPC controller ``landing`` of :class:`LandingMission`, and the
rest of the loop is the mission's: the PX4-like rate autopilot and thrust-priority allocation
(:class:`~hmas.sim.systems.landing.Autopilot`), the RK4 quadrotor plant, the moving platform,
the ground contact (:class:`~hmas.sim.contact.GroundContact`) and the sensors of
:mod:`hmas.sensing.landing_sensors`.

Observation (``Box`` float64, shape (10,), or (17,) with ``observe_estimate=True``)::

    [0:3]   measured unit bearing to the platform, body frame (x fwd, y left, z up); zeros
            when no sample (dropout, out of the field of view)
    [3]     1.0 when the bearing was measured at this step, else 0.0
    [4]     measured altitude above the ground [m] (0.0 when no sample; all metric entries
            are clipped to ±OBS_LIMIT_M = 1000)
    [5]     1.0 when the altitude was measured, else 0.0
    [6:10]  attitude estimate q̂ [w, x, y, z] (body to world, with the estimator's noise)
    [10:13] (observe_estimate) KF (5.9) estimate of the platform relative position p_r [m]
    [13:16] (observe_estimate) KF estimate of the relative velocity v_r [m/s]
    [16]    (observe_estimate) 1.0 once the KF has been initialised by a decoded sample

Action (``Box`` float32 in [-1, 1], shape (4,)): ``a[0]`` the collective thrust ``f_z = (a[0]
+ 1)/2 * thrust_max`` [N] (``thrust_max`` = the NMPC thrust bound ``f_z_max`` of Table 5.2:
20 N simulation, 15 N experiment; ``a[0] = -1`` cuts the motors), ``a[1:4]`` the body rates
``ω_d = a[1:4] * rate_max`` [rad/s] (``rate_max`` = 1.5 rad/s, Table 5.1). Out-of-range values
are clipped; a wrongly shaped or non-finite action raises
:class:`~hmas.errors.InvalidInputError`.

Reward: ``-distance_weight * Ts * |p_xy - p_t,xy|`` per step (true horizontal distance to the
platform centre, [m s]); at touchdown (first ground contact after take-off) ``+success_reward``
when it is a *success* (on the platform, horizontal error <= ``success_radius`` and vertical
speed <= ``max_touchdown_speed``), ``-failure_penalty`` otherwise, minus ``10 * xy_error``.
Termination: touchdown, leaving ``max_distance`` of the platform, or a non-finite state
(``-failure_penalty``); truncation at the mission's ``t_max``. ``info`` carries ``t`` [s],
``phase`` (``flying``/``touchdown``/``out_of_bounds``/``diverged``), the true position of the
UAV relative to the platform ``p_rel = p - p_t`` [m] (the convention of the KF's ``p_r``)
and at the end ``touchdown`` (``xy_error`` [m], ``vz`` [m/s],
``on_platform``) and ``success``.

Options: the mission (``mission=`` or ``kind=`` ``"simulation"``/``"experiment"`` presets of
:meth:`LandingMission.preset`, which bring the vehicle, the thrust mismatch of the lab, the
sensors and the path), the platform ``path`` (a :class:`~hmas.models.target.TargetPath` or a
name of :data:`~hmas.models.target.PATH_KINDS` with ``path_kwargs``) and the time it starts
moving ``platform_start_s`` (the env has no supervisor to start it on ``tracking``), bearing
faults (``bearing_dropout_prob`` per sample, ``bearing_dropouts`` intervals [s]) and wind.
The hmas quadrotor plant has no wind input; ``wind_force`` (3,) [N], a constant world-frame
force on the body, is applied by this module's own plant (the same RK4 of (5.3)-(5.4) plus
the force) — a steady wind, no gusts and no aerodynamic drag model.

Randomness: the three sensor streams and the attitude noise come from
:func:`hmas.sensing.landing_sensors.sensor_generators` ``(seed)`` with the seed of
``reset(seed=...)`` (so ``reset(seed=s)`` sees the same sensor noise as
``LandingMission.run(seed=s)``) or, without a seed, one drawn from the env's ``np_random``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hmas.envs import INSTALL_HINT, CachedStage, require_backend

gym = require_backend("gymnasium")
from gymnasium import spaces  # noqa: E402

from hmas.campaign.stats import is_finite  # noqa: E402
from hmas.control.landing import LandingCommand, LandingController  # noqa: E402
from hmas.errors import InvalidConfigError, InvalidInputError  # noqa: E402
from hmas.estimation.landing import RelativeKF, try_decode  # noqa: E402
from hmas.models.integrators import rk4_step  # noqa: E402
from hmas.models.quadrotor import (  # noqa: E402
    AttitudeEstimator,
    QuadrotorParams,
    quadrotor_dynamics,
)
from hmas.models.target import TargetPath, make_path  # noqa: E402
from hmas.sensing.landing_sensors import (  # noqa: E402
    AltitudeSensor,
    BearingSensor,
    sensor_generators,
)
from hmas.sim.contact import GroundContact  # noqa: E402
from hmas.sim.engine import Event, Simulation, ticks_per_period  # noqa: E402
from hmas.sim.systems.landing import (  # noqa: E402
    Autopilot,
    LandingMission,
    MovingPlatform,
    QuadrotorPlant,
    state_stage,
)

__all__ = ["BearingLandingEnv", "NMPCLandingPolicy", "WindQuadrotorPlant", "OBS_BASE",
           "OBS_ESTIMATE", "OBS_LIMIT_M", "INSTALL_HINT"]

OBS_BASE = 10
"""Observation length without the KF estimate."""
OBS_ESTIMATE = 17
"""Observation length with ``observe_estimate=True``."""
OBS_LIMIT_M = 1000.0
"""Bound of the altitude [m] and KF entries [m, m/s] in the observation (values are clipped)."""


@dataclass(frozen=True)
class WindQuadrotorPlant:
    """The hmas quadrotor (RK4 of (5.3)-(5.4)) with a constant world-frame force.

    Attributes
    ----------
    params : QuadrotorParams
        The true vehicle.
    force : tuple
        (3,) force [N] in the world frame (z up) added to the thrust and gravity.
    dt : float
        Step [s].
    """

    params: QuadrotorParams
    force: tuple
    dt: float = 0.002
    name: str = "hmas+wind"

    def _f(self, x: np.ndarray, u: np.ndarray, params: QuadrotorParams) -> np.ndarray:
        xd = quadrotor_dynamics(x, u, params)
        xd[3:6] += np.asarray(self.force, float) / params.mass
        return xd

    def step(self, x: np.ndarray, u: np.ndarray, t: float) -> np.ndarray:
        """State (13,) after one step with the squared rotor speeds ``u`` (4,) held."""
        xn = rk4_step(self._f, x, np.asarray(u, float), self.params, self.dt)
        xn[6:10] /= np.linalg.norm(xn[6:10])
        return xn


class _ActionHold:
    """Engine controller ``landing``: the env's last action as a LandingCommand."""

    name = "landing"

    def __init__(self, period: float) -> None:
        self.period = period
        self.command = LandingCommand(0.0, np.zeros(3), "env", True, {})

    def step(self, t: float, signals: dict) -> LandingCommand:
        return self.command


def _check_nonneg(name: str, v: float, strict: bool = False) -> float:
    ok = is_finite(v) and (v > 0 if strict else v >= 0)
    if not ok:
        raise InvalidConfigError(f"BearingLandingEnv {name} = {v!r}; accepted: a finite number "
                                 f"{'> 0' if strict else '>= 0'}")
    return float(v)


class BearingLandingEnv(gym.Env):
    """Bearing-and-altitude landing on a moving platform (see the module docstring).

    Parameters
    ----------
    mission : LandingMission, optional
        The mission whose vehicle, sensors, autopilot, path, ``plant_dt``, ``Ts`` and
        ``t_max`` the env uses; its controller config gives ``thrust_max`` and ``rate_max``.
        None: ``LandingMission.preset(kind)``.
    kind : {"simulation", "experiment"}
        Preset when ``mission`` is None (§5.4.4 IRIS-like or §5.4.5 QAV250-like with the
        10 % thrust mismatch).
    path : TargetPath or str, optional
        Replaces the mission's platform path; a name of ``PATH_KINDS`` is built with
        ``make_path(path, **path_kwargs)``.
    path_kwargs : dict, optional
    platform_start_s : float
        Time [s] at which the platform starts moving along its path.
    bearing_dropout_prob : float, optional
        Probability that a bearing sample is lost (replaces the mission's).
    bearing_dropouts : sequence of (t_start, t_end), optional
        Intervals [s] without bearing samples (replaces the mission's).
    wind_force : array_like (3,), optional
        Constant world-frame force [N] on the vehicle (steady wind); None: no wind (the hmas
        plant itself).
    observe_estimate : bool
        Append the KF (5.9) estimate (p_r, v_r, initialised flag) to the observation.
    success_radius : float
        [m] largest horizontal touchdown error of a success.
    max_touchdown_speed : float
        [m/s] largest vertical speed at contact of a success.
    max_distance : float
        [m] distance to the platform beyond which the episode ends as a failure.
    distance_weight, success_reward, failure_penalty : float
        Reward terms (module docstring).
    t_max : float, optional
        Episode length [s] (truncation); None: the mission's ``t_max``.
    start_jitter : float
        [m] the start on the ground is drawn uniformly in the mission's ``start`` ± this along
        x and y (from ``np_random``); 0: always the mission's start.

    Raises
    ------
    InvalidConfigError
        On a bad option (the message lists what is accepted).
    """

    metadata = {"render_modes": [], "render_fps": 33}

    def __init__(self, mission: LandingMission | None = None, *, kind: str = "simulation",
                 path: TargetPath | str | None = None, path_kwargs: dict | None = None,
                 platform_start_s: float = 10.0, bearing_dropout_prob: float | None = None,
                 bearing_dropouts: Any = None, wind_force: Any = None,
                 observe_estimate: bool = False, success_radius: float = 0.25,
                 max_touchdown_speed: float = 1.0, max_distance: float = 30.0,
                 distance_weight: float = 0.1, success_reward: float = 100.0,
                 failure_penalty: float = 100.0, t_max: float | None = None,
                 start_jitter: float = 0.0, render_mode: str | None = None) -> None:
        if mission is None:
            mission = LandingMission.preset(kind)
        if not isinstance(mission, LandingMission):
            raise InvalidConfigError("BearingLandingEnv mission must be a LandingMission "
                                     "(e.g. LandingMission.preset('simulation')) or None")
        if path is not None:
            if isinstance(path, str):
                path = make_path(path, **(path_kwargs or {}))
            elif not isinstance(path, TargetPath):
                raise InvalidConfigError("BearingLandingEnv path must be a TargetPath or a "
                                         "path kind name of hmas.models.target.PATH_KINDS")
            mission = mission.with_(path=path)
        bchanges: dict = {}
        if bearing_dropout_prob is not None:
            p = _check_nonneg("bearing_dropout_prob", bearing_dropout_prob)
            if p >= 1:
                raise InvalidConfigError(f"bearing_dropout_prob = {p}; accepted: [0, 1) (use "
                                         "bearing_dropouts intervals to lose every sample)")
            bchanges["dropout_prob"] = p
        if bearing_dropouts is not None:
            bchanges["dropouts"] = tuple(tuple(float(v) for v in iv) for iv in bearing_dropouts)
        if bchanges:
            mission = mission.with_(bearing=replace(mission.bearing, **bchanges))
        if wind_force is not None:
            w = np.asarray(wind_force, dtype=float)
            if w.shape != (3,) or not np.all(np.isfinite(w)):
                raise InvalidConfigError(f"wind_force must be 3 finite numbers [N] (world "
                                         f"frame), got {wind_force!r}")
            wind_force = tuple(w.tolist())
        if render_mode is not None:
            raise InvalidConfigError(f"render_mode {render_mode!r}: this env has no rendering; "
                                     "accepted: None")
        self.mission = mission
        self.render_mode = None
        self.platform_start_s = _check_nonneg("platform_start_s", platform_start_s)
        self.wind_force = wind_force
        self.observe_estimate = bool(observe_estimate)
        self.success_radius = _check_nonneg("success_radius", success_radius, True)
        self.max_touchdown_speed = _check_nonneg("max_touchdown_speed", max_touchdown_speed, True)
        self.max_distance = _check_nonneg("max_distance", max_distance, True)
        self.distance_weight = _check_nonneg("distance_weight", distance_weight)
        self.success_reward = _check_nonneg("success_reward", success_reward)
        self.failure_penalty = _check_nonneg("failure_penalty", failure_penalty)
        self.t_max = mission.t_max if t_max is None else _check_nonneg("t_max", t_max, True)
        self.start_jitter = _check_nonneg("start_jitter", start_jitter)
        self.Ts = float(mission.controller.Ts)
        self.ticks = ticks_per_period(self.Ts, mission.plant_dt, "controller Ts")
        self.thrust_max = float(mission.controller.weights.f_z_max)
        self.rate_max = float(mission.controller.rate_max)

        n = OBS_ESTIMATE if self.observe_estimate else OBS_BASE
        low = np.zeros(n)
        high = np.ones(n)
        low[0:3] = -1.0
        low[4], high[4] = -OBS_LIMIT_M, OBS_LIMIT_M
        low[6:10] = -1.0
        if self.observe_estimate:
            low[10:16], high[10:16] = -OBS_LIMIT_M, OBS_LIMIT_M
        self.observation_space = spaces.Box(low, high, dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        self._sim: Simulation | None = None

    # ------------------------------------------------------------------ conversions
    def action_to_command(self, action: Any) -> tuple[float, np.ndarray]:
        """``(f_z [N], ω_d (3,) [rad/s])`` of a normalised action (clipped to [-1, 1])."""
        a = np.asarray(action, dtype=float)
        if a.shape != (4,) or not np.all(np.isfinite(a)):
            raise InvalidInputError(f"action must be 4 finite numbers in [-1, 1] (thrust, body "
                                    f"rates), got shape {a.shape}")
        a = np.clip(a, -1.0, 1.0)
        return 0.5 * (a[0] + 1.0) * self.thrust_max, a[1:4] * self.rate_max

    def command_to_action(self, thrust_n: float, body_rates: Any) -> np.ndarray:
        """The normalised action (4,) float32 of a thrust [N] and body rates (3,) [rad/s]."""
        a = np.empty(4)
        a[0] = 2.0 * float(thrust_n) / self.thrust_max - 1.0
        a[1:4] = np.asarray(body_rates, float) / self.rate_max
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    @staticmethod
    def decode_observation(obs: np.ndarray) -> dict:
        """The measurements in an observation: ``bearing`` (3,) or None, ``altitude`` [m] or
        None, ``attitude`` (4,), and with the estimate ``p_r``, ``v_r`` (3,) or None."""
        o = np.asarray(obs, dtype=float)
        out = {"bearing": o[0:3].copy() if o[3] > 0.5 else None,
               "altitude": float(o[4]) if o[5] > 0.5 else None,
               "attitude": o[6:10].copy()}
        if o.shape[0] == OBS_ESTIMATE:
            ok = o[16] > 0.5
            out["p_r"] = o[10:13].copy() if ok else None
            out["v_r"] = o[13:16].copy() if ok else None
        return out

    # ------------------------------------------------------------------ the loop
    def _build(self, stream_seed: int, start: np.ndarray) -> None:
        m = self.mission
        r_b, r_a, r_q = sensor_generators(stream_seed)
        bs = BearingSensor(m.bearing, r_b)
        als = AltitudeSensor(m.altitude, r_a)
        att = AttitudeEstimator(m.attitude, r_q)
        platform = MovingPlatform(m.path)
        platform.start_at(self.platform_start_s)
        contact = GroundContact(platform.position)
        true = m.plant_vehicle or m.vehicle
        plant = QuadrotorPlant(true, m.plant_dt) if self.wind_force is None else \
            WindQuadrotorPlant(true, self.wind_force, m.plant_dt)
        Ts = self.Ts

        def bearing(t, x, s):
            p_t = s["target"][0]
            return bs.measure(t, x[0:3], x[6:10], p_t) if np.linalg.norm(x[0:3] - p_t) > 1e-6 \
                else None

        stages = [CachedStage("target", Ts, lambda t, x, s: platform.state(t)),
                  CachedStage("attitude", Ts, lambda t, x, s: att.attitude(x[6:10])),
                  CachedStage("bearing", Ts, bearing),
                  CachedStage("altitude", Ts, lambda t, x, s: als.measure(t, x[0:3]))]
        if self.observe_estimate:
            kf = RelativeKF(m.controller.kf)
            min_vertical = m.controller.min_vertical
            last: dict = {}

            def estimate(t, x, s):
                if kf.z_initialized and "t" in last:
                    kf.predict(t - last["t"])
                last["t"] = t
                z = s["altitude"]
                dec = try_decode(s["bearing"], z, s["attitude"], min_vertical=min_vertical)
                if dec.valid:
                    kf.update(dec.p_r)
                elif z is not None and z > -1.0:
                    kf.update_altitude(z)
                return kf.p_r.copy(), kf.v_r.copy(), bool(kf.initialized)

            stages.append(CachedStage("estimate", Ts, estimate))
        stages.append(state_stage(plant.dt))
        self._hold = _ActionHold(Ts)
        controllers = [self._hold, Autopilot(m.vehicle, m.rate, att, plant.dt)]

        def touchdown(t, x, s):
            return "touchdown" if contact.touchdown is not None else None

        x0 = np.zeros(13)
        x0[0:2] = start
        x0[6] = 1.0
        self._sim = Simulation(plant, x0, stages=stages, controllers=controllers,
                               contact=contact, command="autopilot",
                               events=[Event("touchdown", touchdown, when="step")])
        self._stages = stages[:-1]
        self._contact = contact
        self._platform = platform

    def _observe(self) -> np.ndarray:
        sim = self._sim
        t, x, s = sim.t, sim.x, sim.signals
        for st in self._stages:  # the samples at t (the engine's next tick reuses them)
            s[st.name] = st.measure(t, x, s)
        o = np.zeros(self.observation_space.shape[0])
        b = s["bearing"]
        if b is not None:
            o[0:3] = np.clip(b, -1.0, 1.0)
            o[3] = 1.0
        z = s["altitude"]
        if z is not None:
            o[4], o[5] = np.clip(z, -OBS_LIMIT_M, OBS_LIMIT_M), 1.0
        o[6:10] = np.clip(s["attitude"], -1.0, 1.0)
        if self.observe_estimate:
            p_r, v_r, ok = s["estimate"]
            o[10:13] = np.clip(p_r, -OBS_LIMIT_M, OBS_LIMIT_M)
            o[13:16] = np.clip(v_r, -OBS_LIMIT_M, OBS_LIMIT_M)
            o[16] = float(ok)
        return o

    def _info(self, phase: str) -> dict:
        sim = self._sim
        p_t = self._platform.position(sim.t)
        return {"t": sim.t, "phase": phase, "p_rel": (sim.x[0:3] - p_t).copy()}

    def reset(self, *, seed: int | None = None, options: dict | None = None
              ) -> tuple[np.ndarray, dict]:
        """Start a new episode on the ground at the mission's start (± ``start_jitter``);
        returns ``(obs, info)``.

        ``seed`` seeds ``np_random`` and the sensor streams; ``options`` is not used (None or
        an empty mapping)."""
        super().reset(seed=seed)
        if options:
            raise InvalidConfigError(f"BearingLandingEnv.reset options {sorted(options)}: none "
                                     "are accepted (give options to the constructor)")
        stream = int(seed) if seed is not None else int(self.np_random.integers(0, 2**62))
        start = np.asarray(self.mission.start, dtype=float)
        if self.start_jitter > 0:
            start = start + self.np_random.uniform(-self.start_jitter, self.start_jitter, 2)
        self._build(stream, start)
        self._done = False
        return self._observe(), self._info("flying")

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Hold ``action`` for one controller period ``Ts`` (``Ts / plant_dt`` engine ticks)."""
        if self._sim is None:
            raise InvalidConfigError("call reset() before step()")
        if self._done:
            raise InvalidConfigError("the episode has ended: call reset() before step()")
        f_z, w_d = self.action_to_command(action)
        self._hold.command = LandingCommand(float(f_z), w_d, "env", True, {})
        sim = self._sim
        for _ in range(self.ticks):
            if not sim.tick():
                break
        terminated, phase = False, "flying"
        reward = 0.0
        info: dict = {}
        if sim.stop_reason == "divergence" or not np.all(np.isfinite(sim.x)):
            self._done = True
            # p_rel as in every other step's info (NaN where the state is no longer finite)
            return (np.zeros(self.observation_space.shape[0]), -self.failure_penalty, True,
                    False, {**self._info("diverged"), "success": False})
        obs = self._observe()
        rel = self._platform.position(sim.t) - sim.x[0:3]
        reward -= self.distance_weight * self.Ts * float(np.linalg.norm(rel[:2]))
        td = self._contact.touchdown
        if td is not None:
            terminated, phase = True, "touchdown"
            success = bool(td["on_platform"] and td["xy_error"] <= self.success_radius
                           and abs(td["vz"]) <= self.max_touchdown_speed)
            reward += (self.success_reward if success else -self.failure_penalty)
            reward -= 10.0 * td["xy_error"]
            info = {"touchdown": {"t": td["t"], "xy_error": td["xy_error"], "vz": td["vz"],
                                  "on_platform": bool(td["on_platform"])},
                    "success": success}
        elif float(np.linalg.norm(rel)) > self.max_distance:
            terminated, phase = True, "out_of_bounds"
            reward -= self.failure_penalty
            info = {"success": False}
        truncated = not terminated and sim.t >= self.t_max - 1e-9
        if truncated:
            info = {"success": False}
        self._done = terminated or truncated
        return obs, float(reward), terminated, truncated, {**self._info(phase), **info}


class NMPCLandingPolicy:
    """The hmas landing controller (decoder, KF, NMPC, supervisor) as a policy of the env.

    Parameters
    ----------
    env : BearingLandingEnv
        Gives the controller config and the vehicle the NMPC assumes (its mission's), and the
        action scaling. The env's ``platform_start_s`` plays the part of the supervisor's
        platform start.
    backend : str, optional
        NMPC backend (default: the mission's); CasADi is needed (``pip install casadi``).

    Notes
    -----
    Call :meth:`reset` at each ``env.reset`` and :meth:`act` with each observation and the
    ``info["t"]`` of the env. The controller sees only the observation's measurements.
    """

    def __init__(self, env: BearingLandingEnv, backend: str | None = None) -> None:
        base = getattr(env, "unwrapped", env)
        if not isinstance(base, BearingLandingEnv):
            raise InvalidInputError("NMPCLandingPolicy needs a BearingLandingEnv")
        self.env = base
        m = base.mission
        self.controller = LandingController(m.controller, m.vehicle,
                                            backend=backend or m.backend)
        self.reset()

    def reset(self) -> None:
        """Forget the controller's state (estimator, supervisor, warm start)."""
        self.controller.reset(0.0)
        self.last: LandingCommand | None = None

    def act(self, obs: np.ndarray, t: float) -> np.ndarray:
        """The action (4,) for the observation ``obs`` at time ``t`` [s]."""
        d = self.env.decode_observation(obs)
        cmd = self.controller.step(float(t), d["bearing"], d["altitude"], d["attitude"])
        self.last = cmd
        if cmd.thrust_n <= 0.0:
            return np.array([-1.0, 0.0, 0.0, 0.0], dtype=np.float32)
        return self.env.command_to_action(cmd.thrust_n, cmd.body_rates)
