"""Seeded, paired closed loops of the §2.5 formation team, built from flat settings.

A :class:`PairedRuns` holds every number and name one run of the thesis team depends on (team
sizes and graph, start spread, bearing noise, settling threshold, SA and MA gains) as plain
fields, so a whole setting travels as one JSON mapping (e.g. a campaign config:
``PairedRuns(**config["scenario"])``). The seed of a run spawns two independent streams, the
start (:func:`~hmas.sim.systems.formation.sample_start`) and the bearing noise: the SA and the
MA run of one seed start from the same state and draw the same noise, so their metrics are
paired. Example::

    runs = PairedRuns(horizon=150.0, dt=0.05, sigma_deg=0.5, noise_model="exp",
                      threshold_deg=0.75, ugv_side=4.0, uav_radius=2.0, uav_height=3.0,
                      init_half_width=6.0, yaw0_deg=30.0, min_separation=0.3,
                      sa_scaling="inverse", ma_k_ugv=2.0, ma_k_uav=2.0, ma_kp=0.6,
                      ma_ki=0.04, ma_kd=0.0, ma_i_limit=2.0, ma_ugv_law="chordal",
                      ugv_graph="complete")
    sa, start = runs.run("SA", 2.0, seed=1)
    ma, _ = runs.run("MA", 1.0, seed=1)          # same start and noise as ``sa``
    sa.t_s, ma.t_s

For your own team build the controllers with :func:`~hmas.sim.systems.formation.sa_controller`
/ :func:`~hmas.sim.systems.formation.ma_controller` and call
:func:`~hmas.sim.systems.formation.simulate` directly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from hmas.control.formation.ma import MAParams, PIDGains
from hmas.errors import InvalidConfigError
from hmas.sim.systems import formation as fsys

__all__ = ["CONTROLLERS", "PairedRuns", "trace"]

CONTROLLERS = ("SA", "MA")
"""Controller names of :meth:`PairedRuns.controller`."""

_thesis_team = lru_cache(maxsize=8)(fsys.thesis_team)


@dataclass(frozen=True)
class PairedRuns:
    """The closed loops of one setting of the §2.5 team, one per seed.

    Attributes
    ----------
    horizon, dt : float
        Longest simulated time and control period [s] (:class:`~hmas.sim.systems.formation.
        SimSettings`).
    sigma_deg : float
        Bearing noise per tangent axis [deg].
    noise_model : str
        Bearing noise model (:data:`hmas.geometry.noise.NOISE_MODELS`).
    threshold_deg : float
        Settling threshold on α [deg].
    ugv_side, uav_radius, uav_height : float
        Desired formation [m] (:func:`~hmas.sim.systems.formation.thesis_team`).
    init_half_width, yaw0_deg, min_separation : float
        Start spread [m], yaw spread [deg], least start distance [m]
        (:func:`~hmas.sim.systems.formation.sample_start`).
    sa_scaling : str
        SA edge weight (:data:`hmas.control.formation.sa.SCALINGS`: 1/d or d).
    ma_k_ugv, ma_k_uav : float
        MA gains of the UGV and UAV sub-formation laws.
    ma_kp, ma_ki, ma_kd, ma_i_limit : float
        Leader-follower PID gains [1/s], [1/s²], [-] and integral clamp (one set for all
        three PIDs).
    ma_ugv_law : str
        MA UGV sub-formation law (:data:`hmas.control.formation.ma.UGV_LAWS`).
    ugv_graph : str
        UGV sensing graph (:data:`hmas.sim.systems.formation.THESIS_GRAPHS`).
    """

    horizon: float
    dt: float
    sigma_deg: float
    noise_model: str
    threshold_deg: float
    ugv_side: float
    uav_radius: float
    uav_height: float
    init_half_width: float
    yaw0_deg: float
    min_separation: float
    sa_scaling: str
    ma_k_ugv: float
    ma_k_uav: float
    ma_kp: float
    ma_ki: float
    ma_kd: float
    ma_i_limit: float
    ma_ugv_law: str
    ugv_graph: str

    def team(self) -> fsys.Team:
        """The §2.5 team of these sizes and graph (cached per process)."""
        return _thesis_team(self.ugv_side, self.uav_radius, self.uav_height, self.ugv_graph)

    def controller(self, which: str, gain: float):
        """A fresh controller: ``"SA"`` with ``k_c = gain``, or ``"MA"`` with these gains and
        ``gain_scale = gain``; raises :class:`~hmas.errors.InvalidConfigError` for another
        name."""
        team = self.team()
        if which == "SA":
            return fsys.sa_controller(team, gain, self.sa_scaling)
        if which == "MA":
            pid = PIDGains(self.ma_kp, self.ma_ki, self.ma_kd, self.ma_i_limit)
            return fsys.ma_controller(team, MAParams(self.ma_k_ugv, self.ma_k_uav, pid, pid,
                                                     pid, gain, self.ma_ugv_law),
                                      check_rigidity=False)
        raise InvalidConfigError(f"unknown controller {which!r}; accepted: "
                                 f"{', '.join(CONTROLLERS)}")

    def streams(self, seed: int) -> tuple[fsys.Start, np.random.Generator]:
        """The start of run ``seed`` and its noise generator (``SeedSequence(seed)`` spawns
        both)."""
        rng_init, rng_noise = (np.random.default_rng(x)
                               for x in np.random.SeedSequence(seed).spawn(2))
        start = fsys.sample_start(self.team(), rng_init, self.init_half_width, self.yaw0_deg,
                                  self.min_separation)
        return start, rng_noise

    def settings(self, record: bool = False) -> fsys.SimSettings:
        """The closed-loop settings (angles in rad); ``record`` keeps every sample."""
        return fsys.SimSettings(dt=self.dt, horizon=self.horizon,
                                sigma=math.radians(self.sigma_deg), noise_model=self.noise_model,
                                record=record, threshold=math.radians(self.threshold_deg))

    def run(self, which: str, gain: float, seed: int,
            record: bool = False) -> tuple[fsys.FormationRun, fsys.Start]:
        """One closed loop of controller ``which`` (:meth:`controller`) from run ``seed``:
        ``(run, start)``."""
        start, rng_noise = self.streams(seed)
        return (fsys.simulate(self.team(), self.controller(which, gain), start, rng_noise,
                              self.settings(record)), start)

    def run_batch(self, which: str, gain: float,
                  seeds: Sequence[int]) -> list[tuple[fsys.FormationRun, fsys.Start]]:
        """:meth:`run` for every seed of ``seeds`` in one batched engine call
        (:func:`~hmas.sim.systems.formation.simulate_batch`); entry ``b`` equals
        ``run(which, gain, seeds[b])`` bit for bit (same starts, noise draws, arithmetic)."""
        if not len(seeds):
            return []
        streams = [self.streams(sd) for sd in seeds]
        ctl = self.controller(which, gain) if which == "SA" else \
            [self.controller(which, gain) for _ in seeds]
        runs = fsys.simulate_batch(self.team(), ctl, [st for st, _ in streams],
                                   [r for _, r in streams], self.settings())
        return [(r, st) for r, (st, _) in zip(runs, streams)]


def trace(run: fsys.FormationRun, max_samples: int = 200) -> dict:
    """A recorded run (``record=True``) thinned to at most ``max_samples`` evenly spaced
    samples: ``t`` (K,) [s], ``positions`` (K, n, 3) [m], ``quaternions`` (K, n, 4),
    ``alpha_deg`` (K,) [deg] and ``t_s`` [s] (None: unsettled); first and last sample kept."""
    n = len(run.time)
    idx = np.unique(np.round(np.linspace(0, n - 1, min(n, max_samples))).astype(int))
    return {"t": run.time[idx], "positions": run.positions[idx], "t_s": run.t_s,
            "quaternions": run.quaternions[idx], "alpha_deg": np.degrees(run.alpha[idx])}
