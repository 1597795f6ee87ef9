"""MuJoCo cross-check of the tilting quadrotor (thesis ch. 4): an independent multibody plant.

The MJCF model is generated from a :class:`~hmas.models.tilting.params.TiltingParams`
(:func:`mjcf_xml`), never typed by hand::

    world
    └── body "body"       free joint; mass m_b - 4 m_r, inertia so that the whole vehicle has
        │                  J_B about its CoM (the rotors' point masses are part of J_B in hmas)
        └── body "rotor_i" (x4) at P_i, oriented R_Z(β_i); hinge "tilt_i" about its x axis
                           (α_i), then hinge "spin_i" about the tilted z axis (w_i); mass m_r
                           at its origin, diagonal inertia J_r; site "site_i" at its origin

The tilt and spin joints sit in one body (MuJoCo applies a body's joints in order, giving
``R_Z(β_i) R_X(α_i) R_Z(θ_i)``) because hmas gives the tilting arm/motor frame no inertia of its
own and MuJoCo refuses a massless moving body.

Conventions (both sides): world z up, gravity ``-g e_z``; the free joint's ``qpos[3:7]`` is the
body-to-world quaternion scalar first (as hmas's ``q``), ``qvel[0:3]`` the world velocity of the
body origin (= the vehicle CoM, as hmas's ``v``: all rotor CoMs lie on their tilt and spin
axes, so the CoM is fixed in the body), ``qvel[3:6]`` the body-frame angular rate (hmas's
``ω_B``). ``qpos`` of ``tilt_i`` is ``α_i`` (``^B R_i = R_Z(β_i) R_X(α_i)``, (4.1)); ``qvel`` of
``spin_i`` is ``w_i`` (``w > 0`` counter-clockwise about ``z_i``). The spin angle is MuJoCo's own
(hmas does not track it: the rotor is axisymmetric, ``J_r = diag(J_x, J_x, J_z)``).

Inputs, all MuJoCo actuators (``ctrl``, ``gear`` 1):

* ``tau_x_i``: motor on joint ``tilt_i``, ``ctrl = τ_x,i`` [N m] (servo torque; its reaction
  acts on the body through the joint, as ``-^B R_i τ_x e1`` in (4.7));
* ``tau_z_i``: motor on joint ``spin_i``, ``ctrl = τ_z,i`` [N m] (motor torque, reaction on
  the body through the joint);
* ``thrust_i``: site force along the rotor's ``z`` at ``P_i``, ``ctrl = σ_i k_t w_i|w_i|`` [N]
  (an external force: no reaction on another body);
* ``drag_i``: site torque about the rotor's ``z``, ``ctrl = -k_m w_i|w_i|`` [N m] (external
  torque on the rotor only, as ``τ_ext`` in (4.6); the body feels it through the joints).

The thrust and drag controls depend on the state: :meth:`MujocoTilting.set_input` sets them
from the current ``w``, and the plant resets them before every MuJoCo step (MuJoCo holds
``ctrl`` over its RK4 step, hmas re-evaluates ``w|w|`` at the RK4 stages: a local error of second
order, a drift of first order in the step, see :func:`hold_convergence`).

What is compared:

* :func:`acceleration_table`: generalized accelerations of MuJoCo (``mj_forward``) against
  :func:`hmas.models.tilting.accurate_dynamics` (physical variant) at random states and
  inputs, per component (linear, angular, tilt, spin);
* :func:`flight_comparison`: the NMPC and FL closed loops of :mod:`hmas.sim.systems.tilting`
  on the engine, once with the hmas plant and once with :class:`MujocoTiltingPlant`;
* :func:`render_gif`: an offscreen-rendered GIF of a flight (needs an OpenGL backend, e.g.
  ``MUJOCO_GL=egl``).

Report (the numbers of ``docs/mujoco.md``)::

    python -m hmas.interop.mujoco_tilting [--states 200] [--flights] [--duration 20]

MuJoCo is an optional dependency (``pip install "hmas[mujoco]"``), imported inside functions.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hmas.control.pid import pid_step
from hmas.control.tilting.limits import attitude_error_angle
from hmas.control.tilting.plant import NS_PID, initial_pid_state, pid_configs
from hmas.errors import BackendUnavailableError, InvalidConfigError, InvalidInputError
from hmas.models.tilting.accurate import NU_ACCURATE, NX_ACCURATE, accurate_dynamics
from hmas.models.tilting.params import TiltingParams, get_params

__all__ = ["require_mujoco", "mjcf_xml", "MujocoTilting", "MujocoTiltingPlant",
           "random_state_input", "acceleration_table", "AccelerationRow", "fly_on",
           "hold_convergence",
           "flight_comparison", "render_gif",
           "COMPONENTS"]

INSTALL_HINT = 'pip install "hmas[mujoco]"'

COMPONENTS = {
    "linear (v_dot) [m/s^2]": slice(7, 10),
    "angular (omega_B_dot) [rad/s^2]": slice(10, 13),
    "tilt (alpha_ddot) [rad/s^2]": slice(17, 21),
    "spin (w_dot) [rad/s^2]": slice(21, 25),
}
"""Compared components of ``ẋ`` (name -> slice of the 25-state derivative)."""


def require_mujoco():
    """The ``mujoco`` module, or :class:`~hmas.errors.BackendUnavailableError` with the
    install hint."""
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise BackendUnavailableError(
            f"the MuJoCo cross-check needs the mujoco package: {INSTALL_HINT}") from exc
    return mujoco


def _fmt(a) -> str:
    return " ".join(repr(float(v)) for v in np.asarray(a, dtype=float).reshape(-1))


def _parallel(m: float, c: np.ndarray) -> np.ndarray:
    """Inertia of a point mass ``m`` at ``c`` about the origin, (3, 3)."""
    c = np.asarray(c, dtype=float)
    return m * (float(c @ c) * np.eye(3) - np.outer(c, c))


def mjcf_xml(params: TiltingParams, *, rotor_mass: float = 0.05, timestep: float = 1e-3,
             substeps: int = 1) -> str:
    """The MJCF model of the vehicle (module docstring), generated from ``params``.

    Parameters
    ----------
    params : TiltingParams
        Mass, inertias, motor positions, tilt-plane angles, gravity.
    rotor_mass : float
        Mass given to each rotor body [kg], taken out of the body's mass and inertia so that
        the vehicle's total mass is ``m_b`` and its inertia about the CoM (without the rotors'
        own ``J_r``) is ``J_B``. hmas lumps the rotors' point masses into ``m_b`` and ``J_B``;
        MuJoCo needs a moving body to have mass; any value in
        ``(0, m_b / 4)`` that keeps the body's inertia positive gives the same
        dynamics (a test checks two values agree).
    timestep : float
        Plant step ``dt`` [s]; MuJoCo's step is ``timestep / substeps`` (RK4).
    substeps : int
        MuJoCo steps per plant step.

    Returns
    -------
    str
        MJCF XML.
    """
    if not 0.0 < rotor_mass < params.m_b / 4.0:
        raise InvalidConfigError(f"rotor_mass must be in (0, m_b/4), got {rotor_mass}")
    if not (timestep > 0 and int(substeps) >= 1):
        raise InvalidConfigError("need timestep > 0 and substeps >= 1")
    P = params.P
    m_body = params.m_b - 4.0 * rotor_mass
    c_body = -rotor_mass * P.sum(axis=0) / m_body  # keeps the vehicle CoM at the body origin
    I_body = params.J_B_mat - _parallel(m_body, c_body)
    for p in P:
        I_body = I_body - _parallel(rotor_mass, p)
    if np.linalg.eigvalsh(I_body).min() <= 0:
        raise InvalidConfigError(
            f"rotor_mass {rotor_mass} kg leaves the body a non-positive inertia; use less")
    full = [I_body[0, 0], I_body[1, 1], I_body[2, 2], I_body[0, 1], I_body[0, 2], I_body[1, 2]]
    Jx, Jy, Jz = params.J_r
    arm_len = float(np.linalg.norm(P[:, :2], axis=1).max())
    prop_r = 0.45 * arm_len
    lines = [
        f'<mujoco model="hmas_tilting_{params.name}">',
        '  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>',
        f'  <option timestep="{float(timestep) / int(substeps)!r}" integrator="RK4" '
        f'gravity="0 0 {-params.g!r}">',
        '    <flag contact="disable"/>',
        '  </option>',
        '  <visual><global offwidth="640" offheight="480"/></visual>',
        '  <default><geom contype="0" conaffinity="0"/></default>',
        '  <asset><texture name="grid" type="2d" builtin="checker" rgb1="0.85 0.85 0.85" '
        'rgb2="0.6 0.6 0.6" width="64" height="64"/>',
        '    <material name="grid" texture="grid" texrepeat="20 20"/></asset>',
        '  <worldbody>',
        '    <light pos="0 0 6" dir="0 0 -1" directional="true"/>',
        '    <geom name="floor" type="plane" size="10 10 0.1" pos="0 0 -1.5" material="grid"/>',
        '    <body name="body" pos="0 0 0">',
        '      <freejoint name="root"/>',
        f'      <inertial pos="{_fmt(c_body)}" mass="{m_body!r}" fullinertia="{_fmt(full)}"/>',
        f'      <geom type="box" size="{0.25 * arm_len!r} {0.25 * arm_len!r} 0.02" '
        'rgba="0.2 0.2 0.6 1"/>',
    ]
    for i in range(4):
        b = params.beta[i]
        quat = [math.cos(b / 2), 0.0, 0.0, math.sin(b / 2)]  # R_Z(β_i)
        lines += [
            f'      <geom type="capsule" fromto="0 0 0 {_fmt(P[i])}" size="0.008" '
            'rgba="0.3 0.3 0.3 1"/>',
            f'      <body name="rotor_{i + 1}" pos="{_fmt(P[i])}" quat="{_fmt(quat)}">',
            f'        <joint name="tilt_{i + 1}" type="hinge" axis="1 0 0"/>',
            f'        <joint name="spin_{i + 1}" type="hinge" axis="0 0 1"/>',
            f'        <inertial pos="0 0 0" mass="{rotor_mass!r}" '
            f'diaginertia="{Jx!r} {Jy!r} {Jz!r}"/>',
            f'        <geom type="cylinder" pos="0 0 0.03" size="{prop_r!r} 0.003" '
            f'rgba="{"0.1 0.7 0.1" if params.sigma[i] > 0 else "0.7 0.1 0.1"} 0.5"/>',
            f'        <geom type="box" pos="0 0 0.034" size="{prop_r!r} 0.01 0.002" '
            'rgba="0.1 0.1 0.1 1"/>',
            '        <geom type="cylinder" size="0.015 0.02" rgba="0.8 0.4 0.1 1"/>',
            f'        <site name="site_{i + 1}" pos="0 0 0"/>',
            '      </body>',
        ]
    lines += ['    </body>', '  </worldbody>', '  <actuator>']
    for i in range(4):
        lines.append(f'    <motor name="tau_x_{i + 1}" joint="tilt_{i + 1}" gear="1"/>')
    for i in range(4):
        lines.append(f'    <motor name="tau_z_{i + 1}" joint="spin_{i + 1}" gear="1"/>')
    for i in range(4):
        lines.append(f'    <motor name="thrust_{i + 1}" site="site_{i + 1}" gear="0 0 1 0 0 0"/>')
    for i in range(4):
        lines.append(f'    <motor name="drag_{i + 1}" site="site_{i + 1}" gear="0 0 0 0 0 1"/>')
    lines += ['  </actuator>', '</mujoco>', '']
    return "\n".join(lines)


class MujocoTilting:
    """The MJCF vehicle in MuJoCo with the hmas 25-state mapping.

    Parameters
    ----------
    params : TiltingParams
    rotor_mass, timestep, substeps
        As :func:`mjcf_xml`.

    Attributes
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
    """

    def __init__(self, params: TiltingParams, *, rotor_mass: float = 0.05,
                 timestep: float = 1e-3, substeps: int = 1) -> None:
        mj = require_mujoco()
        self._mj = mj
        self.params = params
        self.xml = mjcf_xml(params, rotor_mass=rotor_mass, timestep=timestep, substeps=substeps)
        self.model = mj.MjModel.from_xml_string(self.xml)
        self.data = mj.MjData(self.model)
        self.substeps = int(substeps)
        m = self.model

        def jid(name: str) -> int:
            return mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, name)

        root = jid("root")
        self._qp0, self._qv0 = int(m.jnt_qposadr[root]), int(m.jnt_dofadr[root])
        tilt = [jid(f"tilt_{i}") for i in range(1, 5)]
        spin = [jid(f"spin_{i}") for i in range(1, 5)]
        self._tilt_qp = np.array([m.jnt_qposadr[j] for j in tilt])
        self._tilt_qv = np.array([m.jnt_dofadr[j] for j in tilt])
        self._spin_qp = np.array([m.jnt_qposadr[j] for j in spin])
        self._spin_qv = np.array([m.jnt_dofadr[j] for j in spin])
        self._kw = np.asarray(params.sigma, dtype=float) * params.k_t

    # ---- state mapping ---------------------------------------------------------------
    def set_state(self, x: np.ndarray) -> None:
        """Write the hmas state ``x`` (25,) into ``qpos``/``qvel`` (spin angles kept)."""
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.shape != (NX_ACCURATE,):
            raise InvalidInputError(f"tilting state must have length 25, got {x.shape}")
        d, a, b = self.data, self._qp0, self._qv0
        d.qpos[a:a + 3] = x[0:3]
        d.qpos[a + 3:a + 7] = x[3:7] / np.linalg.norm(x[3:7])
        d.qvel[b:b + 3] = x[7:10]
        d.qvel[b + 3:b + 6] = x[10:13]
        d.qpos[self._tilt_qp] = x[13:17]
        d.qvel[self._tilt_qv] = x[17:21]
        d.qvel[self._spin_qv] = x[21:25]

    def get_state(self) -> np.ndarray:
        """The hmas state (25,) of the current ``qpos``/``qvel``."""
        d, a, b = self.data, self._qp0, self._qv0
        return np.concatenate([d.qpos[a:a + 3], d.qpos[a + 3:a + 7], d.qvel[b:b + 3],
                               d.qvel[b + 3:b + 6], d.qpos[self._tilt_qp],
                               d.qvel[self._tilt_qv], d.qvel[self._spin_qv]])

    def set_input(self, u: np.ndarray) -> None:
        """Actuator controls from ``u = [τ_x (4), τ_z (4)]`` [N m] and the current spin rates
        (thrust ``σ k_t w|w|``, drag ``-k_m w|w|``)."""
        u = np.asarray(u, dtype=float).reshape(-1)
        if u.shape != (NU_ACCURATE,):
            raise InvalidInputError(f"tilting input must have length 8, got {u.shape}")
        w = self.data.qvel[self._spin_qv]
        ww = w * np.abs(w)
        self.data.ctrl[0:8] = u
        self.data.ctrl[8:12] = self._kw * ww
        self.data.ctrl[12:16] = -self.params.k_m * ww

    def accelerations(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """MuJoCo's ``ẋ`` (25,) in the hmas layout at ``(x, u)`` (``mj_forward``).

        The kinematic rows (``ṗ = v``, ``q̇ = ½ q ⊗ [0, ω]``, ``α̇``) are filled from the state
        as hmas does; the dynamic rows come from MuJoCo's ``qacc``.
        """
        self.set_state(x)
        self.set_input(u)
        self._mj.mj_forward(self.model, self.data)
        x = self.get_state()
        q, wB = x[3:7], x[10:13]
        qdot = 0.5 * np.array([[-q[1], -q[2], -q[3]], [q[0], -q[3], q[2]],
                               [q[3], q[0], -q[1]], [-q[2], q[1], q[0]]]) @ wB
        qa, b = self.data.qacc, self._qv0
        return np.concatenate([x[7:10], qdot, qa[b:b + 3], qa[b + 3:b + 6], x[17:21],
                               qa[self._tilt_qv], qa[self._spin_qv]])

    def step(self, u: np.ndarray) -> None:
        """Advance one plant step (``substeps`` MuJoCo RK4 steps) with ``u`` held and the
        thrust/drag controls refreshed from ``w`` before each MuJoCo step."""
        for _ in range(self.substeps):
            self.set_input(u)
            self._mj.mj_step(self.model, self.data)


class MujocoTiltingPlant:
    """Engine plant on MuJoCo: the low-level PIDs (4.33) at ``dt`` and the MJCF vehicle,
    advanced one controller interval per :meth:`step`; a drop-in for
    :class:`hmas.sim.systems.tilting.TiltingPlantStep`.

    Parameters
    ----------
    params : TiltingParams
        Plant parameters.
    dt : float
        PID step [s] (1 ms as the hmas plant).
    interval : float
        Engine step = controller interval [s] (a whole multiple of ``dt``).
    substeps : int
        MuJoCo RK4 steps per ``dt``.
    rotor_mass : float
        As :func:`mjcf_xml`.

    State ``[x (25), s (16)]`` (accurate-model state, PID state as
    :mod:`hmas.control.tilting.plant`); command ``[α̇_r (4), w_r (4)]`` [rad/s].
    """

    def __init__(self, params: TiltingParams, dt: float = 1e-3, interval: float = 0.01,
                 substeps: int = 1, rotor_mass: float = 0.05) -> None:
        self.params = params
        self.dt = float(interval)
        n = self.dt / float(dt)
        if abs(n - round(n)) > 1e-9 or round(n) < 1:
            raise InvalidConfigError(f"interval {interval} s is not a multiple of dt {dt} s")
        self.n_pid = int(round(n))
        self.sim = MujocoTilting(params, rotor_mass=rotor_mass, timestep=dt, substeps=substeps)
        self._tilt, self._spin = pid_configs(params, float(dt))

    def initial_state(self, x0: np.ndarray | None = None) -> np.ndarray:
        """``[x0, PIDs in equilibrium with x0]`` (41,); hover at the origin by default."""
        x0 = self.params.hover_state() if x0 is None else np.asarray(x0, dtype=float)
        return np.concatenate([x0.reshape(25), initial_pid_state(self.params, x0.reshape(25))])

    def step(self, xs: np.ndarray, u: np.ndarray, t: float) -> np.ndarray:
        """Advance ``[x, s]`` by one interval with the references ``u`` (8,) held."""
        xs = np.asarray(xs, dtype=float)
        r = np.asarray(u, dtype=float).reshape(8)
        x, s = xs[:25], xs[25:25 + NS_PID].copy()
        if not np.allclose(self.sim.get_state(), x, rtol=0.0, atol=0.0):
            self.sim.set_state(x)  # only when the engine hands a state MuJoCo did not make
        for _ in range(self.n_pid):
            x = self.sim.get_state()
            tau_x, s[0:4], s[4:8] = pid_step(s[0:4], s[4:8], r[0:4] - x[17:21], self._tilt)
            tau_x = tau_x - self.params.tau_x_damping * x[17:21]
            tau_z, s[8:12], s[12:16] = pid_step(s[8:12], s[12:16], r[4:8] - x[21:25], self._spin)
            self.sim.step(np.concatenate([tau_x, tau_z]))
        return np.concatenate([self.sim.get_state(), s])


# ---- acceleration comparison ---------------------------------------------------------------
def random_state_input(rng: np.random.Generator, params: TiltingParams) -> tuple[np.ndarray,
                                                                                 np.ndarray]:
    """A random state (25,) and input (8,) well inside the flight envelope but far from hover:
    position uniform in ±5 m per axis, attitude uniform on SO(3), ``|v| <= 5`` m/s,
    ``|ω_B| <= 3`` rad/s per axis, ``|α| <= α_max``, ``|α̇| <= 5`` rad/s,
    ``|w| ∈ [w_min, w_max]`` with the set's spin signs, ``|τ_x| <= 0.05`` N m, ``τ_z``
    within ±50 % of the hover drag around it."""
    x = np.zeros(NX_ACCURATE)
    x[0:3] = rng.uniform(-5, 5, 3)
    q = rng.normal(size=4)
    x[3:7] = q / np.linalg.norm(q)
    x[7:10] = rng.uniform(-5, 5, 3) / math.sqrt(3)
    x[10:13] = rng.uniform(-3, 3, 3)
    x[13:17] = rng.uniform(-params.alpha_max, params.alpha_max, 4)
    x[17:21] = rng.uniform(-5, 5, 4)
    x[21:25] = np.asarray(params.sigma) * rng.uniform(params.w_min, params.w_max, 4)
    u = np.zeros(NU_ACCURATE)
    u[0:4] = rng.uniform(-0.05, 0.05, 4)
    u[4:8] = np.asarray(params.sigma) * params.tau_z_hover * rng.uniform(0.5, 1.5, 4)
    return x, u


@dataclass(frozen=True)
class AccelerationRow:
    """Agreement of one component over the sampled states.

    Attributes
    ----------
    component : str
    max_abs_err : float
        ``max |ẋ_mujoco - ẋ_hmas|`` over states and entries (unit of the component).
    rms_value : float
        RMS of the hmas values (the scale the error compares with).
    max_rel_err : float
        ``max_abs_err / rms_value``.
    """

    component: str
    max_abs_err: float
    rms_value: float
    max_rel_err: float


def acceleration_table(params: TiltingParams | str = "authors_code", n_states: int = 200,
                       seed: int = 0, rotor_mass: float = 0.05,
                       variant: str = "physical") -> list[AccelerationRow]:
    """MuJoCo against hmas's accurate model at ``n_states`` random states and inputs
    (:func:`random_state_input`), one row per component of :data:`COMPONENTS`.

    ``variant="physical"`` is the model hmas flies; ``"thesis"`` (the terms as printed in
    §4.3.2) is offered to show what a wrong gyroscopic/frame-rate term looks like here.

    Returns
    -------
    list of AccelerationRow
    """
    params = get_params(params) if isinstance(params, str) else params
    if int(n_states) < 1:
        raise InvalidInputError(f"n_states must be >= 1, got {n_states}")
    sim = MujocoTilting(params, rotor_mass=rotor_mass)
    rng = np.random.default_rng(seed)
    err = {k: [] for k in COMPONENTS}
    val = {k: [] for k in COMPONENTS}
    for _ in range(int(n_states)):
        x, u = random_state_input(rng, params)
        a_mj = sim.accelerations(x, u)
        a_h = accurate_dynamics(x, u, params, variant)
        for k, sl in COMPONENTS.items():
            err[k].append(np.abs(a_mj[sl] - a_h[sl]))
            val[k].append(a_h[sl])
    rows = []
    for k in COMPONENTS:
        e = float(np.max(err[k]))
        rms = float(np.sqrt(np.mean(np.square(val[k]))))
        rows.append(AccelerationRow(k, e, rms, e / rms if rms > 0 else math.inf))
    return rows


def hold_convergence(params: TiltingParams | str = "authors_code", substeps: Sequence[int] =
                     (1, 2, 4), duration: float = 1.0, seed: int = 0) -> list[dict]:
    """Open-loop drift between the hmas plant and the MuJoCo plant under one held command.

    Both plants start in hover and hold the same random references (tilt rates uniform in
    ±1 rad/s, spin rates 5 % above hover) for ``duration`` seconds, PIDs in the loop.
    MuJoCo holds the thrust and drag controls over each of its RK4 steps while hmas
    re-evaluates ``w|w|`` at the RK4 stages, so the drift is first order in MuJoCo's step:
    it should halve each time ``substeps`` doubles (a model difference would not shrink).

    Returns
    -------
    list of dict
        Per ``substeps``: ``substeps``, ``max_dp_m`` position, ``max_domega`` body rate
        [rad/s], ``max_dw`` spin rate [rad/s] differences at the end.
    """
    from hmas.sim.systems.tilting import TiltingPlantStep

    params = get_params(params) if isinstance(params, str) else params
    h = TiltingPlantStep(params, "physical", 1e-3, 0.01)
    xs0 = h.initial_state()
    rng = np.random.default_rng(seed)
    r = np.concatenate([rng.uniform(-1, 1, 4), 1.05 * xs0[21:25]])
    n = int(round(duration / 0.01))
    a = xs0.copy()
    for _ in range(n):
        a = h.step(a, r, 0.0)
    rows = []
    for sub in substeps:
        m = MujocoTiltingPlant(params, 1e-3, 0.01, substeps=int(sub))
        m.sim.set_state(xs0[:25])
        b = xs0.copy()
        for _ in range(n):
            b = m.step(b, r, 0.0)
        rows.append({"substeps": int(sub), "max_dp_m": float(np.abs(a[0:3] - b[0:3]).max()),
                     "max_domega": float(np.abs(a[10:13] - b[10:13]).max()),
                     "max_dw": float(np.abs(a[21:25] - b[21:25]).max())})
    return rows


# ---- flight comparison ---------------------------------------------------------------------
def _metrics(t: np.ndarray, x: np.ndarray, p_ref: np.ndarray, t_start: float) -> dict:
    win = t >= t_start
    ep = np.linalg.norm(x[win, 0:3] - p_ref[win], axis=1)
    return {"e_p_cm": float(100 * ep.mean()),
            "e_theta_mrad": float(1000 * attitude_error_angle(x[win, 3:7]).mean()),
            "e_p_max_cm": float(100 * ep.max())}


def fly_on(plant: str, traj_id: int, controller: str, params: TiltingParams | str =
           "authors_code", *, substeps: int = 1, **settings) -> dict:
    """One closed loop of :func:`hmas.sim.systems.tilting.build_loop` on the engine with the
    hmas plant (``plant="hmas"``) or the MuJoCo plant (``"mujoco"``).

    The loop is the engine's; for ``"mujoco"`` its plant is a :class:`MujocoTiltingPlant`
    (``build_loop(..., plant_step=...)``) with the same ``dt`` and interval, state layout and
    command; ``substeps`` MuJoCo steps per 1 ms plant step.

    Returns
    -------
    dict
        ``e_p_cm``, ``e_theta_mrad``, ``e_p_max_cm`` over ``[t_start, duration]`` (None when
        the run stopped early), ``stop_reason``, ``t_stop`` [s] (end of the run),
        ``t`` (K,), ``x`` (K, 25), ``p_ref`` (K, 3).
    """
    from hmas.control.tilting.trajectory import trajectory
    from hmas.sim.systems.tilting import SimConfig, build_loop

    if plant not in ("hmas", "mujoco"):
        raise InvalidConfigError(f"plant must be 'hmas' or 'mujoco', got {plant!r}")
    params = get_params(params) if isinstance(params, str) else params
    cfg = SimConfig(controller=controller, **settings)
    mp = (MujocoTiltingPlant(params, cfg.dt, cfg.period, substeps=substeps)
          if plant == "mujoco" else None)
    sim, _parts = build_loop(trajectory(traj_id), params, params, cfg, plant_step=mp)
    res = sim.run(cfg.duration, final_sample=True)
    rec = res.records
    out = {"stop_reason": res.stop_reason, "t_stop": float(res.t), "t": rec["t"], "x": rec["x"],
           "p_ref": rec["p_ref"]}
    if res.stop_reason in ("diverged", "divergence"):
        out.update(e_p_cm=None, e_theta_mrad=None, e_p_max_cm=None)
    else:
        out.update(_metrics(rec["t"], rec["x"], rec["p_ref"], cfg.t_start))
    return out


def flight_comparison(traj_ids: Sequence[int] = (1, 2, 3), controllers: Sequence[str] =
                      ("NMPC", "FL"), params: TiltingParams | str = "authors_code", *,
                      substeps: int = 1, **settings) -> list[dict]:
    """Errors of the same closed loops on the hmas plant and on the MuJoCo plant.

    Parameters
    ----------
    traj_ids : sequence of int
        Table 4.4 trajectories.
    controllers : sequence of {"NMPC", "FL"}
    params : TiltingParams or str
    substeps : int
        MuJoCo RK4 steps per 1 ms plant step (:func:`hold_convergence`).
    **settings
        :class:`hmas.sim.systems.tilting.SimConfig` fields (``duration``, ``t_start``...).

    Returns
    -------
    list of dict
        One per (trajectory, controller): ``traj``, ``controller``, ``hmas`` and ``mujoco``
        metrics (``e_p_cm``, ``e_theta_mrad``, ``e_p_max_cm``, ``stop_reason``, ``t_stop``) and
        ``max_dp_cm``, the largest distance between the two flown positions at the logged
        times [cm], and ``x_mujoco`` (K, 25) the states flown on MuJoCo (for
        :func:`render_gif`).
    """
    rows = []
    for k in traj_ids:
        for c in controllers:
            a = fly_on("hmas", k, c, params, **settings)
            b = fly_on("mujoco", k, c, params, substeps=substeps, **settings)
            n = min(len(a["t"]), len(b["t"]))
            dp = float(100 * np.max(np.linalg.norm(a["x"][:n, 0:3] - b["x"][:n, 0:3], axis=1)))
            keep = ("e_p_cm", "e_theta_mrad", "e_p_max_cm", "stop_reason", "t_stop")
            rows.append({"traj": k, "controller": c, "hmas": {q: a[q] for q in keep},
                         "mujoco": {q: b[q] for q in keep}, "max_dp_cm": dp,
                         "x_mujoco": b["x"]})
    return rows


# ---- rendering -------------------------------------------------------------------------
def render_gif(path, states: np.ndarray, params: TiltingParams | str = "authors_code", *,
               fps: float = 20.0, width: int = 480, height: int = 360,
               max_frames: int = 120) -> Path:
    """Offscreen-render the hmas states ``states`` (K, 25) in MuJoCo and write a GIF.

    Needs an OpenGL backend (set ``MUJOCO_GL=egl`` or ``osmesa`` before importing mujoco) and
    Pillow; raises :class:`~hmas.errors.BackendUnavailableError` otherwise.
    """
    mj = require_mujoco()
    params = get_params(params) if isinstance(params, str) else params
    states = np.asarray(states, dtype=float)
    if states.ndim != 2 or states.shape[1] != 25 or len(states) == 0:
        raise InvalidInputError(f"states must be (K, 25), got {states.shape}")
    try:
        from PIL import Image
    except ImportError as exc:  # pragma: no cover
        raise BackendUnavailableError("render_gif needs Pillow: pip install pillow") from exc
    sim = MujocoTilting(params)
    try:
        renderer = mj.Renderer(sim.model, height=height, width=width)
    except Exception as exc:  # mujoco raises plain errors when no GL context can be made
        raise BackendUnavailableError(
            f"MuJoCo offscreen rendering unavailable ({exc}); set MUJOCO_GL=egl or osmesa"
        ) from exc
    cam = mj.MjvCamera()
    cam.type = mj.mjtCamera.mjCAMERA_FREE
    cam.distance, cam.elevation, cam.azimuth = 1.6, -20.0, 135.0
    idx = np.unique(np.linspace(0, len(states) - 1, min(max_frames, len(states))).astype(int))
    frames = []
    spin = np.zeros(4)
    for j, k in enumerate(idx):
        sim.set_state(states[k])
        spin += 0.02 * j  # visible but not aliased spin of the propeller bars
        sim.data.qpos[sim._spin_qp] = spin * np.asarray(params.sigma)
        mj.mj_forward(sim.model, sim.data)
        cam.lookat[:] = states[k, 0:3]
        renderer.update_scene(sim.data, camera=cam)
        frames.append(Image.fromarray(renderer.render()))
    renderer.close()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(1000 / fps),
                   loop=0)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m hmas.interop.mujoco_tilting``: the acceleration table, optionally the
    flight comparison and a GIF."""
    ap = argparse.ArgumentParser(prog="python -m hmas.interop.mujoco_tilting",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--params", default="authors_code")
    ap.add_argument("--states", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--flights", action="store_true", help="also fly trajectories 1-3")
    ap.add_argument("--traj", type=int, nargs="+", default=[1, 2, 3],
                    help="trajectories flown with --flights")
    ap.add_argument("--controllers", nargs="+", default=["NMPC", "FL"],
                    choices=["NMPC", "FL"], help="controllers flown with --flights")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--substeps", type=int, default=1,
                    help="MuJoCo RK4 steps per 1 ms plant step in the flights")
    ap.add_argument("--gif", default="", help="write a GIF of the first MuJoCo flight to "
                    "this path (needs --flights and MUJOCO_GL=egl)")
    a = ap.parse_args(argv)
    for variant in ("physical", "thesis"):
        rows = acceleration_table(a.params, a.states, a.seed, variant=variant)
        print(f"accelerations, MuJoCo vs hmas accurate model ({variant} variant), {a.states} "
              f"random states, params {a.params}, seed {a.seed}")
        print(f"{'component':36s} {'max |err|':>11s} {'rms value':>11s} {'max rel':>10s}")
        for r in rows:
            print(f"{r.component:36s} {r.max_abs_err:11.3e} {r.rms_value:11.3e} "
                  f"{r.max_rel_err:10.2e}")
        print()
    print("open-loop drift after 1 s, same held command (hmas RK4 vs MuJoCo RK4 with "
          "thrust/drag held per MuJoCo step)")
    for h in hold_convergence(a.params):
        print(f"  substeps {h['substeps']}: |dp| {h['max_dp_m']:.3e} m, |d omega| "
              f"{h['max_domega']:.3e} rad/s, |d w| {h['max_dw']:.3e} rad/s")
    if a.flights:
        t_start = min(5.0, a.duration / 2)
        fr = flight_comparison(a.traj, a.controllers, params=a.params, duration=a.duration,
                               t_start=t_start, substeps=a.substeps)
        print(f"\nflights, {a.duration:g} s, MuJoCo substeps {a.substeps}, errors over "
              f"[{t_start:g}, {a.duration:g}] s "
              "(e_p mean position error [cm], e_theta mean attitude error [mrad])")
        print(f"{'traj':>4s} {'ctrl':>5s} {'e_p hmas':>9s} {'e_p mujoco':>11s} "
              f"{'e_th hmas':>10s} {'e_th mujoco':>12s} {'max |dp| cm':>12s}  stop hmas / mujoco")
        for r in fr:
            h, m = r["hmas"], r["mujoco"]

            def f(v):
                return f"{v:.3f}" if v is not None else "-"

            print(f"{r['traj']:4d} {r['controller']:>5s} {f(h['e_p_cm']):>9s} "
                  f"{f(m['e_p_cm']):>11s} {f(h['e_theta_mrad']):>10s} "
                  f"{f(m['e_theta_mrad']):>12s} {r['max_dp_cm']:12.4f}  "
                  f"{h['stop_reason']} {h['t_stop']:.3f} s / {m['stop_reason']} "
                  f"{m['t_stop']:.3f} s")
        if a.gif:
            x = next(r["x_mujoco"] for r in fr)
            print("gif:", render_gif(a.gif, x, a.params))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
