"""Feedback-linearisation baseline of Ryll et al. (2014), thesis (4.36)-(4.38).

Internal model: the simplified model (4.23) without ``ω × Jω`` and with the *unnormalised*
squared spin rates ``ū = w²`` [rad²/s²]. Differentiating the translational dynamics once and
the rotational dynamics once more gives (4.36)::

    [p⃛; ω̈] = A(α, ū, q) [ū̇; α̇] + b(α, ū, q, ω),   A (6 x 8), b (6,)

    p̈ = -g e3 + R(q) f(α, ū)/m,   p⃛ = R(q)([ω]_x f + ∂f/∂ū ū̇ + ∂f/∂α α̇)/m
    ω̇ = J^-1 τ(α, ū),             ω̈ = J^-1(∂τ/∂ū ū̇ + ∂τ/∂α α̇)

The control (4.37) is ``[ū̇; α̇] = A^+(ν - b) + (I - A^+ A) z`` with the linear outer loop
(the authors' gains, docs/errata.md#fl-gains-not-printed: ``K_p = 28.5/271/857``,
``K_o = 45/675/3375``, i.e. triple poles at -9.5 and -15)::

    ν_p = p⃛_r + K_p1 (p̈_r - p̈) + K_p2 (v_r - v) + K_p3 (p_r - p)
    ν_o = ω̈_r + K_o1 (ω̇_r - ω̇) + K_o2 (ω_r - ω) + K_o3 e_o,   e_o = 2 vec(q^-1 ∘ q_r)

and ``z = -∇H`` on the ``ū̇`` entries, ``H = Σ h(ū_i)`` the potential (4.38) (errata), here in
the squared-rate variable ``ū`` (the authors' code names its bounds ``w_bar2_min``,
``w_bar2_rest``: ``ū_min = (0.01 w_max)²``, ``ū_rest`` = hover, ``k_h1 = 1``, ``k_h2 = 2``)::

    h(ū) = k_h1 tan²(γ1 ū + γ2)                          ū_min < ū <= ū_rest
    h(ū) = k_h2 (ū - ū_rest)² - (ū - ū_rest)² / (ū - ū_max)   ū > ū_rest
    γ1 = π / (2 (ū_rest - ū_min)),  γ2 = -γ1 ū_rest

The outputs follow the same path as the NMPC's: ``α̇`` to the servo PIDs, ``ū̇`` integrated
(``ū_c``), clipped to the rotor limits, square-rooted and signed into ``w_r``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from hmas.geometry.quaternion import quat_product
from hmas.models.tilting._sym import cross_sx, quat_to_rot_sx, require_casadi
from hmas.models.tilting.params import TiltingParams
from hmas.models.tilting.simplified import wrench_sx

__all__ = ["FlGains", "fl_potential_gradient", "fl_model_function", "FeedbackLinearization",
           "BatchFeedbackLinearization"]


@dataclass(frozen=True)
class FlGains:
    """Outer-loop gains (authors' code, docs/errata.md#fl-gains-not-printed) and the potential
    parameters of (4.38)."""

    K_p: tuple[float, float, float] = (28.5, 271.0, 857.0)
    K_o: tuple[float, float, float] = (45.0, 675.0, 3375.0)
    k_h1: float = 1.0
    k_h2: float = 2.0
    potential_gain: float = 1.0  # z = -gain * ∇H


def fl_potential_gradient(u_sq: np.ndarray, u_min: float, u_rest: float, u_max: float,
                          k_h1: float = 1.0, k_h2: float = 2.0) -> np.ndarray:
    """``dh/dū`` of (4.38) elementwise (squared-rate variable), shape like ``u_sq``.

    Below ``u_min`` the barrier is clamped (the gradient of ``u_min + 1e-6`` of the range).
    """
    u = np.asarray(u_sq, dtype=float)
    g1 = np.pi / (2.0 * (u_rest - u_min))
    g2 = -g1 * u_rest
    eps = 1e-3 * (u_rest - u_min)
    ul = u.clip(u_min + eps, u_rest)  # the method: np.clip's values, less call overhead
    arg = g1 * ul + g2
    low = 2.0 * k_h1 * np.tan(arg) / np.cos(arg) ** 2 * g1
    uh = u.clip(u_rest, u_max - 1e-3 * (u_max - u_rest))
    d = uh - u_rest
    den = uh - u_max
    high = 2.0 * k_h2 * d - (2.0 * d * den - d**2) / den**2
    return np.where(u <= u_rest, low, high)


@lru_cache(maxsize=16)
def fl_model_function(params: TiltingParams):
    """CasADi Function ``(q, ω, α, ū) -> (p̈, ω̇, A (6x8), b (6))`` of the FL model."""
    ca = require_casadi()
    q = ca.SX.sym("q", 4)
    om = ca.SX.sym("om", 3)
    al = ca.SX.sym("al", 4)
    us = ca.SX.sym("us", 4)
    f, tau = wrench_sx(al, us, params)
    R = quat_to_rot_sx(q)
    JB = ca.DM(np.asarray(params.J_B))
    pdd = ca.mtimes(R, f) / params.m_b - ca.DM([0, 0, params.g])
    wd = tau / JB
    inp = ca.vertcat(us, al)
    A_t = ca.mtimes(R, ca.jacobian(f, inp)) / params.m_b
    A_r = ca.jacobian(tau, inp) / ca.repmat(JB, 1, 8)
    A = ca.vertcat(A_t, A_r)
    b = ca.vertcat(ca.mtimes(R, cross_sx(om, f)) / params.m_b, ca.SX.zeros(3))
    return ca.Function("fl_model", [q, om, al, us], [pdd, wd, A, b])


@lru_cache(maxsize=32)
def _flat_model_function(params: TiltingParams):
    """:func:`fl_model_function` with its outputs stacked ``[p̈, ω̇, vec(A), b]`` (60,): one
    conversion per call, the same arithmetic."""
    ca = require_casadi()
    f = fl_model_function(params)
    ins = [ca.SX.sym(n, k) for n, k in (("q", 4), ("om", 3), ("al", 4), ("us", 4))]
    pdd, wd, A, b = f(*ins)
    return ca.Function("fl_model_flat", ins, [ca.vertcat(pdd, wd, ca.vec(A), b)])


@lru_cache(maxsize=32)
def _front_function(params: TiltingParams, K_p: tuple, K_o: tuple):
    """The FL step up to the pseudo-inverse as one CasADi function, written as the numpy
    lines of :meth:`FeedbackLinearization.control` (the same operations in the same order;
    the zero references ``zr`` and the attitude reference ``q_r`` are inputs, not constants,
    so that CasADi does not simplify ``0 - x`` or ``x * 0``)::

        (x (25), ū (4), ref (4 x 3 row-major), q_r (4), zr (3)) -> [vec(A) (48), b (6), ν (6)]
    """
    ca = require_casadi()
    x, us = ca.SX.sym("x", 25), ca.SX.sym("us", 4)
    R, qr, zr = ca.SX.sym("ref", 12), ca.SX.sym("q_r", 4), ca.SX.sym("zr", 3)
    p, q, v, om, al = x[0:3], x[3:7], x[7:10], x[10:13], x[13:17]
    pdd, wd, A, b = fl_model_function(params)(q, om, al, us)
    r = [R[3 * i:3 * i + 3] for i in range(4)]
    nu_p = r[3] + K_p[0] * (r[2] - pdd) + K_p[1] * (r[1] - v) + K_p[2] * (r[0] - p)
    e0, *qe = _conj_times([q[i] for i in range(4)], [qr[i] for i in range(4)])
    qv = ca.vertcat(*qe)
    sgn = ca.if_else(e0 != 0, ca.if_else(e0 < 0, -1.0, 1.0), 1.0)
    e_o = (2.0 * sgn) * qv
    nu_o = K_o[0] * (zr - wd) + K_o[1] * (zr - om) + K_o[2] * e_o
    out = ca.densify(ca.vertcat(ca.vec(A), b, nu_p, nu_o))
    return ca.Function("fl_front", [x, us, R, qr, zr], [out])


class FeedbackLinearization:
    """The FL baseline controller (see module docstring).

    Parameters
    ----------
    params : TiltingParams
        Nominal model parameters and actuator limits.
    gains : FlGains, optional
    dt : float
        Controller period [s] (the integrator of ``ū̇`` runs at this rate).
    """

    def __init__(self, params: TiltingParams, gains: FlGains | None = None, dt: float = 0.01):
        self.params = params
        self.gains = gains or FlGains()
        self.dt = float(dt)
        self._f = _flat_model_function(params)
        self._nf = _native_model(params)
        self._front = _native_front(params, tuple(self.gains.K_p), tuple(self.gains.K_o))
        self._eye = np.eye(8)
        self._u_lo = params.w_min**2
        self.sigma = np.asarray(params.sigma, dtype=float)
        self.u_max = params.w_max**2
        self.u_min = (0.01 * params.w_max) ** 2
        self.u_rest = params.w_hover**2
        self.u_c = np.full(4, self.u_rest)
        self.fallbacks = 0

    def reset(self, x: np.ndarray) -> None:
        self.u_c = np.clip(np.asarray(x[21:25], float) ** 2, self.params.w_min**2, self.u_max)
        self.fallbacks = 0

    def control(self, x: np.ndarray, ref: np.ndarray, q_r=None) -> tuple[np.ndarray,
                                                                           np.ndarray]:
        """One step. ``ref`` (4, 3): position reference and its first three derivatives.

        Returns ``(α̇_r (4), w_r (4))``.
        """
        x = np.asarray(x, dtype=float)
        if self._front is not None:
            out = self._front(x, self.u_c, ref, _IDENTITY if q_r is None else q_r, _ZERO3)[0]
            A = np.ascontiguousarray(out[0:48].reshape(8, 6).T)  # vec(A) is column-major
            b, nu = out[48:54], out[54:60]
        else:
            A, b, nu = self._front_numpy(x, ref, q_r)
        return self._finish(A, b, nu)

    def _front_numpy(self, x: np.ndarray, ref: np.ndarray, q_r) -> tuple:
        """``A``, ``b``, ``ν`` of (4.36)-(4.37) in numpy (the compiled front's reference)."""
        p, q, v, om, al = x[0:3], x[3:7], x[7:10], x[10:13], x[13:17]
        if self._nf is None:
            out = self._f(q, om, al, self.u_c).full().reshape(-1)
        else:
            out = self._nf(q, om, al, self.u_c)[0]
        pdd, wd, b = out[0:3], out[3:6], out[54:60]
        A = np.ascontiguousarray(out[6:54].reshape(8, 6).T)  # vec(A) is column-major
        Kp, Ko = self.gains.K_p, self.gains.K_o
        nu = np.empty(6)
        nu[0:3] = ref[3] + Kp[0] * (ref[2] - pdd) + Kp[1] * (ref[1] - v) + Kp[2] * (ref[0] - p)
        qe = _conj_times(q.tolist(), (1.0, 0.0, 0.0, 0.0) if q_r is None else
                         np.asarray(q_r, float).tolist())
        e_o = 2.0 * (math.copysign(1.0, qe[0]) if qe[0] != 0 else 1.0) * np.array(qe[1:])
        nu[3:6] = Ko[0] * (0.0 - wd) + Ko[1] * (0.0 - om) + Ko[2] * e_o
        return A, b, nu

    def _finish(self, A: np.ndarray, b: np.ndarray, nu: np.ndarray) -> tuple:
        """(4.37) from ``A``, ``b``, ``ν``: the input, the ``ū`` integrator, ``w_r``."""
        ud = self._input(A, b, nu, self.u_c)
        if ud is None:
            self.fallbacks += 1
            ud = np.zeros(8)
        self.u_c = (self.u_c + self.dt * ud[0:4]).clip(self._u_lo, self.u_max)
        w_r = self.sigma * np.sqrt(self.u_c)
        return ud[4:8].copy(), w_r

    def _input(self, A: np.ndarray, b: np.ndarray, nu: np.ndarray,
               u_c: np.ndarray) -> np.ndarray | None:
        """``[ū̇; α̇]`` (8,) of (4.37) at ``ū_c`` (4,), or None when the pseudo-inverse
        fails or the input is not finite (the caller's fallback)."""
        try:
            Ap = _pinv(A)
            ud = Ap @ (nu - b)
            z = np.zeros(8)
            z[0:4] = -self.gains.potential_gain * fl_potential_gradient(
                u_c, self.u_min, self.u_rest, self.u_max, self.gains.k_h1,
                self.gains.k_h2)
            ud = ud + (self._eye - Ap @ A) @ z
            if not np.isfinite(ud).all():
                raise FloatingPointError("non-finite FL input")
        except (np.linalg.LinAlgError, FloatingPointError):
            return None
        return ud


class BatchFeedbackLinearization:
    """``n`` :class:`FeedbackLinearization` controllers of the same parameters, gains and
    period stepped in one call (batched worlds of :mod:`hmas.sim.systems.tilting`).

    World ``b`` gets the bits of a one-world controller fed the same states and references:
    the front (model, ``ν``, attitude error) is the same compiled function called once per
    row (:func:`hmas.control.nmpc.native.native_batch_function`), the pseudo-inverse and the
    products are numpy's stacked SVD and matmul, which run LAPACK ``gesdd`` and the BLAS
    products once per world as the one-world calls do, and the rest is elementwise. Without
    a C compiler the worlds are stepped one by one through :class:`FeedbackLinearization`.

    Parameters
    ----------
    params : TiltingParams
        Nominal model parameters and actuator limits (all worlds).
    n : int
        Number of worlds.
    gains : FlGains, optional
    dt : float
        Controller period [s].

    Attributes
    ----------
    u_c : ndarray, shape (n, 4)
        Integrated squared spin-rate commands [rad²/s²].
    fallbacks : ndarray of int, shape (n,)
        Steps per world where the zero input replaced a failed one.
    """

    def __init__(self, params: TiltingParams, n: int, gains: FlGains | None = None,
                 dt: float = 0.01) -> None:
        self.n = int(n)
        self._one = FeedbackLinearization(params, gains, dt)
        one = self._one
        self.params, self.gains, self.dt = params, one.gains, one.dt
        self._front = _native_front_batch(params, tuple(one.gains.K_p), tuple(one.gains.K_o),
                                          self.n)
        self._worlds = ([FeedbackLinearization(params, gains, dt) for _ in range(self.n)]
                        if self._front is None else None)
        self._out = np.zeros((self.n, 60))
        self._all = np.arange(self.n, dtype=np.int64)
        self.u_c = np.full((self.n, 4), one.u_rest)
        self.fallbacks = np.zeros(self.n, dtype=np.int64)

    def reset(self, x: np.ndarray) -> None:
        """Start every world from its state ``x`` (n, >= 25)."""
        x = np.asarray(x, dtype=float)
        self.u_c = np.clip(x[:, 21:25] ** 2, self.params.w_min**2, self._one.u_max)
        self.fallbacks = np.zeros(self.n, dtype=np.int64)
        if self._worlds is not None:
            for b, c in enumerate(self._worlds):
                c.reset(x[b])

    def control(self, x: np.ndarray, ref: np.ndarray, rows: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
        """One step of the worlds ``rows`` (all by default).

        Parameters
        ----------
        x : ndarray, shape (n, >= 25)
            States (rows contiguous; the first 25 entries are read).
        ref : ndarray, shape (n, 4, 3)
            Position reference and its first three derivatives per world.
        rows : ndarray of int, optional
            Worlds to step; the others keep their ``u_c`` and get zero outputs.

        Returns
        -------
        (ndarray (n, 4), ndarray (n, 4))
            ``α̇_r`` and ``w_r`` of every world.
        """
        rows = self._all if rows is None else np.asarray(rows, dtype=np.int64)
        ad = np.zeros((self.n, 4))
        wr = np.zeros((self.n, 4))
        if self._worlds is not None:
            for b in rows:
                c = self._worlds[b]
                ad[b], wr[b] = c.control(x[b], ref[b])
                self.u_c[b], self.fallbacks[b] = c.u_c, c.fallbacks
            return ad, wr
        ref = np.ascontiguousarray(ref, dtype=float).reshape(self.n, 12)
        every = rows.size == self.n
        self._front(None if every else rows, [x[:, :25], self.u_c, ref, _IDENTITY, _ZERO3],
                    [self._out])
        out = self._out if every else self._out[rows]
        u_c = self.u_c if every else self.u_c[rows]
        k = rows.size
        A = np.ascontiguousarray(out[:, 0:48].reshape(k, 8, 6).transpose(0, 2, 1))
        ud = self._inputs(rows, A, out[:, 48:54], out[:, 54:60], u_c)
        one = self._one
        u_c = (u_c + self.dt * ud[:, 0:4]).clip(one._u_lo, one.u_max)
        w = one.sigma * np.sqrt(u_c)
        if every:
            self.u_c = u_c
            return ud[:, 4:8].copy(), w
        self.u_c[rows] = u_c
        ad[rows] = ud[:, 4:8]
        wr[rows] = w
        return ad, wr

    def _inputs(self, rows: np.ndarray, A: np.ndarray, b: np.ndarray, nu: np.ndarray,
                u_c: np.ndarray) -> np.ndarray:
        """``[ū̇; α̇]`` (k, 8) of the k worlds ``rows``: A (k, 6, 8), b and ν (k, 6),
        ``ū_c`` (k, 4); a failed world's row is zero and its fallback counted."""
        one, g = self._one, self.gains
        try:
            Ap = _pinv_stack(A)
        except np.linalg.LinAlgError:  # one world's SVD failed: each world on its own
            return self._inputs_one_by_one(rows, A, b, nu, u_c)
        ud = np.matmul(Ap, (nu - b)[:, :, None])[:, :, 0]
        z = np.zeros(ud.shape)
        z[:, 0:4] = -g.potential_gain * fl_potential_gradient(
            u_c, one.u_min, one.u_rest, one.u_max, g.k_h1, g.k_h2)
        ud = ud + np.matmul(one._eye - np.matmul(Ap, A), z[:, :, None])[:, :, 0]
        bad = ~np.isfinite(ud).all(axis=1)
        if bad.any():
            ud[bad] = 0.0
            self.fallbacks[rows[bad]] += 1
        return ud

    def _inputs_one_by_one(self, rows, A, b, nu, u_c) -> np.ndarray:
        """:meth:`_inputs` world by world (the one-world arithmetic)."""
        ud = np.zeros((A.shape[0], 8))
        for j in range(A.shape[0]):
            got = self._one._input(A[j], b[j], nu[j], u_c[j])
            if got is None:
                self.fallbacks[rows[j]] += 1
            else:
                ud[j] = got
        return ud


def _conj_times(q: list, r) -> tuple:
    """``conj(q) ∘ r`` on Python floats (or CasADi scalars, for the compiled front): the
    operations of :func:`hmas.geometry.quat_multiply` ``(quat_conjugate(q), r)`` in the same
    order (the same bits, without the array wrapping of two 4-vectors)."""
    return quat_product((q[0] * 1.0, q[1] * -1.0, q[2] * -1.0, q[3] * -1.0), r)


def _pinv(A: np.ndarray) -> np.ndarray:
    """``np.linalg.pinv(A)`` (default ``rcond``) with its steps written out: the same SVD,
    cutoff and products, without the wrapper's generic-shape handling."""
    u, s, vt = np.linalg.svd(A, full_matrices=False)
    large = s > 1e-15 * s.max()
    s = np.divide(1, s, where=large, out=s)
    s[~large] = 0
    return np.matmul(vt.T, np.multiply(s[:, None], u.T))


def _pinv_stack(A: np.ndarray) -> np.ndarray:
    """:func:`_pinv` of a stack ``A`` (k, 6, 8): the same SVD, cutoff and products per
    matrix (numpy's stacked ``svd`` and ``matmul`` call LAPACK and BLAS once per matrix)."""
    u, s, vt = np.linalg.svd(A, full_matrices=False)
    large = s > 1e-15 * s.max(axis=-1, keepdims=True)
    s = np.divide(1, s, where=large, out=s)
    s[~large] = 0
    return np.matmul(vt.transpose(0, 2, 1), np.multiply(s[:, :, None], u.transpose(0, 2, 1)))


_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
_ZERO3 = np.zeros(3)


@lru_cache(maxsize=32)
def _native_front(params: TiltingParams, K_p: tuple, K_o: tuple):
    """:func:`_front_function` compiled (:mod:`hmas.control.nmpc.native`), or None."""
    from hmas.control.nmpc.casadi_backend import default_cache_dir
    from hmas.control.nmpc.native import native_function

    return native_function(_front_function(params, K_p, K_o), default_cache_dir())


def _native_front_batch(params: TiltingParams, K_p: tuple, K_o: tuple, n: int):
    """:func:`_front_function` compiled, for ``n`` worlds in one call, or None."""
    from hmas.control.nmpc.casadi_backend import default_cache_dir
    from hmas.control.nmpc.native import native_batch_function

    return native_batch_function([_front_function(params, K_p, K_o)] * n,
                                 default_cache_dir())


@lru_cache(maxsize=32)
def _native_model(params: TiltingParams):
    """:func:`_flat_model_function` compiled (:mod:`hmas.control.nmpc.native`), or None."""
    from hmas.control.nmpc.casadi_backend import default_cache_dir
    from hmas.control.nmpc.native import native_function

    return native_function(_flat_model_function(params), default_cache_dir())
