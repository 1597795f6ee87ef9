"""Optional compiled (Numba) kernels of the batched formation loop (issue 18).

The batched loop of :mod:`hmas.sim.systems.formation` spends its time in numpy call overhead:
about a hundred small numpy calls per lock step, each on arrays of a few hundred numbers, so a
batch costs roughly (steps of its slowest world) x (fixed cost of one step). These kernels do
the work of one stage of one step for all running worlds in one compiled call: the geometry
(rotations, distances, bearings), the noisy bearings, the SA law, the α sums and the
settling update of the probe, and the pose flow of the plant.

Each kernel evaluates the *same IEEE operations in the same order* as the numpy path it
replaces (the component-first helpers of :mod:`hmas.models.kinematics`, the SA law
:func:`hmas.control.formation.sa.sa_command3`, numpy's pairwise row sums and BLAS's
sequential sums of the 0/1 incidence products), with the same libm ``sin``/``cos``/``acos``/
``pow`` calls, so the results are the same bits; the tests compare every kernel with its numpy
twin and whole batches with the kernels on and off. The numpy path stays the reference: it is
used when Numba is not installed, when ``HMAS_NUMBA=0`` is set, when numpy's ``cos``/``sin``/
``arccos``/``**3`` are not libm's on this build (checked on first use), and for the rare steps
the kernels do not cover (a collision, a non-finite body rate).

Numba is an optional dependency (``pip install numba``, extra ``fast``); it is imported on the
first batched run, the kernels are compiled on first use and cached on disk (``cache=True``:
compiling took 16 s on the 2-core build machine, loading from the cache ~0.7 s), so a process
pays the import and the cache load once;
:func:`hmas.sim.systems.formation.warm_up_kernels` does it before a process pool forks its
workers, which then inherit the loaded kernels.
"""

from __future__ import annotations

import math
import os

import numpy as np

__all__ = ["available", "enabled", "set_enabled", "csr_lists", "geometry", "noisy_bearings",
           "sa_law", "alpha_sums", "settle", "step_poses", "PAIRWISE_MAX"]

_STATE: dict = {"loaded": False, "numba": None, "on": True}
_PRIMITIVES = ("_dot", "_sinc", "_pairwise")
_KERNELS = ("_geometry", "_noisy", "_sa", "_alpha", "_settle", "_poses")


def _load() -> None:
    """Import Numba (once, on first use: importing it costs ~0.5 s) and compile the kernels
    lazily (``cache=True``: compiled once per machine, then loaded from disk)."""
    if _STATE["loaded"]:
        return
    _STATE["loaded"] = True
    if os.environ.get("HMAS_NUMBA", "1").strip().lower() in ("0", "false", "no", "off"):
        return
    if not _numpy_uses_libm():
        return  # e.g. numpy's SIMD (SVML) sin/cos: the kernels' libm calls would differ
    try:
        import numba
    except ImportError:  # the numpy path is used
        return
    g = globals()
    for name in _PRIMITIVES + _KERNELS:  # primitives first: the kernels call them
        g[name] = numba.njit(cache=True, fastmath=False, error_model="numpy")(g[name])
    _STATE["numba"] = numba


def _numpy_uses_libm() -> bool:
    """Whether numpy's float64 ``cos``, ``sin``, ``arccos`` and ``x ** 3`` give libm's bits
    (those the kernels call) on a spread of arguments: true on builds without SVML (the
    x86-64 v3 wheels of numpy 2.x); where it fails the kernels are not used."""
    x = np.linspace(-7.0, 7.0, 257)
    x = np.concatenate([x, x * 1e-3, x * 1e-6])
    c = np.linspace(-1.0, 1.0, 257)
    return (np.cos(x).tolist() == [math.cos(v) for v in x.tolist()]
            and np.sin(x).tolist() == [math.sin(v) for v in x.tolist()]
            and np.arccos(c).tolist() == [math.acos(v) for v in c.tolist()]
            and (x ** 3).tolist() == [math.pow(v, 3.0) for v in x.tolist()])


def available() -> bool:
    """Whether the compiled kernels can be used: Numba importable and not disabled by the
    environment variable ``HMAS_NUMBA=0`` (imports Numba on the first call)."""
    _load()
    return _STATE["numba"] is not None


def enabled() -> bool:
    """Whether the batched formation loop uses the kernels now: :func:`available` and not
    switched off with :func:`set_enabled`."""
    return available() and _STATE["on"]


def set_enabled(on: bool) -> bool:
    """Switch the kernels on or off in this process (e.g. to compare with the numpy path);
    returns the previous setting."""
    old = _STATE["on"]
    _STATE["on"] = bool(on)
    return old


def csr_lists(index: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(ptr (n+1,), items)``: for each ``a < n`` the positions ``k`` with ``index[k] == a``
    in increasing order (the edges a 0/1 incidence row sums, in BLAS's order)."""
    index = np.asarray(index, dtype=np.int64)
    order = np.argsort(index, kind="stable").astype(np.int64)
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.add.at(ptr, index + 1, 1)
    return np.cumsum(ptr), order


# --------------------------------------------------------------------------- primitives
def _dot(a0, a1, a2, b0, b1, b2):
    # numpy einsum("ki,ki->k") on a contiguous row: (a0 b0 + a2 b2) + a1 b1, onto +0
    return ((a0 * b0 + a2 * b2) + a1 * b1) + 0.0


def _sinc(x):
    # numpy.sinc: y = pi x; y = where(y, y, eps); sin(y) / y
    y = math.pi * x
    if y == 0.0:
        y = 2.220446049250313e-16
    return math.sin(y) / y


PAIRWISE_MAX = 128
"""Longest row :func:`alpha_sums` sums (numpy's unrolled block; longer rows are split
recursively by numpy, which the kernels do not replay: the caller takes the numpy path)."""


def _pairwise(a, lo, n):
    # numpy's pairwise summation of n <= 128 contiguous values (8 accumulators)
    if n < 8:
        res = -0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0 = a[lo]
    r1 = a[lo + 1]
    r2 = a[lo + 2]
    r3 = a[lo + 3]
    r4 = a[lo + 4]
    r5 = a[lo + 5]
    r6 = a[lo + 6]
    r7 = a[lo + 7]
    i = 8
    stop = n - (n % 8)
    while i < stop:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


# --------------------------------------------------------------------------- stages
def _geometry(X, src, dst):
    k, n = X.shape[1], X.shape[2]
    mu = src.shape[0]
    R = np.empty((3, 3, k, n))
    d = np.empty((k, mu))
    b = np.empty((3, k, mu))
    dmin = np.empty(k)
    for c in range(k):
        for a in range(n):
            w, x, y, z = X[3, c, a], X[4, c, a], X[5, c, a], X[6, c, a]
            # rotations3: (q_u q_v + (q_u' q_v') s) c (+1 on the diagonal)
            R[0, 0, c, a] = (y * y + (z * z) * 1.0) * -2.0 + 1.0
            R[0, 1, c, a] = (x * y + (w * z) * -1.0) * 2.0
            R[0, 2, c, a] = (x * z + (w * y) * 1.0) * 2.0
            R[1, 0, c, a] = (x * y + (w * z) * 1.0) * 2.0
            R[1, 1, c, a] = (x * x + (z * z) * 1.0) * -2.0 + 1.0
            R[1, 2, c, a] = (y * z + (w * x) * -1.0) * 2.0
            R[2, 0, c, a] = (x * z + (w * y) * -1.0) * 2.0
            R[2, 1, c, a] = (y * z + (w * x) * 1.0) * 2.0
            R[2, 2, c, a] = (x * x + (y * y) * 1.0) * -2.0 + 1.0
        m = np.inf
        for e in range(mu):
            i, j = src[e], dst[e]
            f0 = X[0, c, j] - X[0, c, i]
            f1 = X[1, c, j] - X[1, c, i]
            f2 = X[2, c, j] - X[2, c, i]
            de = math.sqrt(_dot(f0, f1, f2, f0, f1, f2))
            d[c, e] = de
            if de < m or de != de:  # numpy's min: a NaN propagates
                m = de
            for r in range(3):  # matTvec3: (M0 v0 + M1 v1) + M2 v2, onto +0
                b[r, c, e] = (((R[0, r, c, i] * f0 + R[1, r, c, i] * f1)
                               + R[2, r, c, i] * f2) + 0.0) / de
        dmin[c] = m
    return R, d, b, dmin


def _noisy(bt, sigma, z):
    k, m = bt.shape[1], bt.shape[2]
    out = np.empty((3, k, m))
    for c in range(k):
        for e in range(m):
            b0, b1, b2 = bt[0, c, e], bt[1, c, e], bt[2, c, e]
            n0, n1, n2 = sigma * z[0, c, e], sigma * z[1, c, e], sigma * z[2, c, e]
            s = _dot(n0, n1, n2, b0, b1, b2)
            v0, v1, v2 = n0 - s * b0, n1 - s * b1, n2 - s * b2
            s = _dot(v0, v1, v2, b0, b1, b2)
            v0, v1, v2 = v0 - s * b0, v1 - s * b1, v2 - s * b2
            t = math.sqrt(_dot(v0, v1, v2, v0, v1, v2))
            ct = math.cos(t)
            sc = _sinc(t / math.pi)
            o0, o1, o2 = ct * b0 + sc * v0, ct * b1 + sc * v1, ct * b2 + sc * v2
            nr = math.sqrt(_dot(o0, o1, o2, o0, o1, o2))
            out[0, c, e] = o0 / nr
            out[1, c, e] = o1 / nr
            out[2, c, e] = o2 / nr
    return out


def _sa(bm, d_c, R, c_src, c_dst, bstar, in_ptr, in_idx, out_ptr, out_idx, S_p, S_o, k_c,
        inverse):
    k, m = bm.shape[1], bm.shape[2]
    n = S_p.shape[2]
    dp = np.empty((3, k, n))
    do = np.empty((3, k, n))
    v = np.empty((3, k, n))
    w = np.empty((3, k, n))
    g = np.empty((3, m))
    t = np.empty((3, m))
    cr = np.empty((3, m))
    rel = np.empty((3, 3))
    up = np.empty(3)
    uo = np.empty(3)
    for c in range(k):
        for e in range(m):
            b0, b1, b2 = bm[0, c, e], bm[1, c, e], bm[2, c, e]
            s0, s1, s2 = bstar[0, e], bstar[1, e], bstar[2, e]
            wgt = 1.0 / d_c[c, e] if inverse else d_c[c, e]
            dots = _dot(b0, b1, b2, s0, s1, s2)
            g0 = wgt * (s0 - dots * b0)
            g1 = wgt * (s1 - dots * b1)
            g2 = wgt * (s2 - dots * b2)
            g[0, e], g[1, e], g[2, e] = g0, g1, g2
            i, j = c_src[e], c_dst[e]
            for r in range(3):  # matTmat3: rel[r, l] = (A0r B0l + A1r B1l) + A2r B2l, +0
                for q in range(3):
                    rel[r, q] = ((R[0, r, c, i] * R[0, q, c, j] + R[1, r, c, i] * R[1, q, c, j])
                                 + R[2, r, c, i] * R[2, q, c, j]) + 0.0
            for r in range(3):  # matTvec3(rel, g)
                t[r, e] = ((rel[0, r] * g0 + rel[1, r] * g1) + rel[2, r] * g2) + 0.0
            cr[0, e] = s1 * b2 - s2 * b1  # cross3(b*, b)
            cr[1, e] = s2 * b0 - s0 * b2
            cr[2, e] = s0 * b1 - s1 * b0
        for a in range(n):
            for r in range(3):
                acc_in = 0.0
                for p in range(in_ptr[a], in_ptr[a + 1]):
                    acc_in += t[r, in_idx[p]]
                acc_out = 0.0
                acc_cr = 0.0
                for p in range(out_ptr[a], out_ptr[a + 1]):
                    acc_out += g[r, out_idx[p]]
                    acc_cr += cr[r, out_idx[p]]
                up[r] = k_c * (acc_in - acc_out)
                uo[r] = k_c * acc_cr
            for r in range(3):  # matTvec3(S, u)
                dp[r, c, a] = ((S_p[0, r, a] * up[0] + S_p[1, r, a] * up[1])
                               + S_p[2, r, a] * up[2]) + 0.0
                do[r, c, a] = ((S_o[0, r, a] * uo[0] + S_o[1, r, a] * uo[1])
                               + S_o[2, r, a] * uo[2]) + 0.0
            for r in range(3):  # matvec3(S, δ): (M_r0 x0 + M_r2 x2) + M_r1 x1, +0
                v[r, c, a] = ((S_p[r, 0, a] * dp[0, c, a] + S_p[r, 2, a] * dp[2, c, a])
                              + S_p[r, 1, a] * dp[1, c, a]) + 0.0
                w[r, c, a] = ((S_o[r, 0, a] * do[0, c, a] + S_o[r, 2, a] * do[2, c, a])
                              + S_o[r, 1, a] * do[1, c, a]) + 0.0
    return dp, do, v, w


def _alpha(b3, met, bstar, gptr, gidx, gsize):
    k = b3.shape[1]
    M = met.shape[0]
    G = gptr.shape[0] - 1
    err = np.empty(M)
    sub = np.empty(M)
    sums = np.empty((G, k))
    for c in range(k):
        for e in range(M):
            x = _dot(b3[0, c, met[e]], b3[1, c, met[e]], b3[2, c, met[e]],
                     bstar[0, e], bstar[1, e], bstar[2, e])
            if x < -1.0:
                x = -1.0
            elif x > 1.0:
                x = 1.0
            err[e] = math.acos(x)
        for gi in range(G):
            L = gptr[gi + 1] - gptr[gi]
            for p in range(L):
                sub[p] = err[gidx[gptr[gi] + p]]
            sums[gi, c] = (0.0 + _pairwise(sub, 0, L)) / gsize[gi]
    return sums


def _settle(sums, idx, ok, B, threshold, t, T, K, count):
    vals = np.zeros((sums.shape[0], B))
    fresh = False
    for c in range(idx.shape[0]):
        b = idx[c]
        for r in range(sums.shape[0]):
            vals[r, b] = sums[r, c]
        if ok[b]:
            for r in range(sums.shape[0]):
                if sums[r, c] < threshold and T[r, b] != T[r, b]:
                    T[r, b] = t
                    K[r, b] = count[b]
                    fresh = True
            count[b] += 1
    return vals, fresh


def _poses(X, R, v, w, dt, planar):
    k, n = X.shape[1], X.shape[2]
    out = np.empty((7, k, n))
    hdt = 0.5 * dt
    for c in range(k):
        for a in range(n):
            w0, w1, w2 = w[0, c, a], w[1, c, a], w[2, c, a]
            v0, v1, v2 = v[0, c, a], v[1, c, a], v[2, c, a]
            f0, f1, f2 = w0 * dt, w1 * dt, w2 * dt
            th2 = _dot(f0, f1, f2, f0, f1, f2)
            if th2 < 1e-8:
                ca = 0.5 - th2 / 24.0
                cb = 1.0 / 6.0 - th2 / 120.0
            else:
                th = math.sqrt(th2)
                ca = (1.0 - math.cos(th)) / (th * th)
                cb = (th - math.sin(th)) / math.pow(th, 3.0)
            p0 = f1 * v2 - f2 * v1  # cross3(φ, v)
            p1 = f2 * v0 - f0 * v2
            p2 = f0 * v1 - f1 * v0
            j0 = (v0 + ca * p0) + cb * (f1 * p2 - f2 * p1)
            j1 = (v1 + ca * p1) + cb * (f2 * p0 - f0 * p2)
            j2 = (v2 + ca * p2) + cb * (f0 * p1 - f1 * p0)
            for r in range(3):  # positions + dt matvec3(R, Jv)
                out[r, c, a] = X[r, c, a] + dt * (((R[r, 0, c, a] * j0 + R[r, 2, c, a] * j2)
                                                   + R[r, 1, c, a] * j1) + 0.0)
            if planar[a]:
                out[2, c, a] = X[2, c, a]
            theta = math.sqrt((w0 * w0 + w1 * w1) + w2 * w2) * dt
            half = 0.5 * theta
            kk = hdt * _sinc(half / math.pi)
            d0, d1, d2, d3 = math.cos(half), kk * w0, kk * w1, kk * w2
            q0, q1, q2, q3 = X[3, c, a], X[4, c, a], X[5, c, a], X[6, c, a]
            o0 = ((q0 * d0 + -(q1 * d1)) + -(q2 * d2)) + -(q3 * d3)
            o1 = ((q0 * d1 + q1 * d0) + q2 * d3) + -(q3 * d2)
            o2 = ((q0 * d2 + -(q1 * d3)) + q2 * d0) + q3 * d1
            o3 = ((q0 * d3 + q1 * d2) + -(q2 * d1)) + q3 * d0
            nr = math.sqrt(((o0 * o0 + o1 * o1) + o2 * o2) + o3 * o3)
            out[3, c, a] = o0 / nr
            out[4, c, a] = o1 / nr
            out[5, c, a] = o2 / nr
            out[6, c, a] = o3 / nr
    return out


# --------------------------------------------------------------------------- wrappers
def geometry(X: np.ndarray, src: np.ndarray, dst: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rotations ``R3`` (3, 3, k, n), distances ``d`` (k, mu), body bearings ``b3``
    (3, k, mu) and the least distance per world (k,) of component-first states ``X``
    (7, k, n) on the edges ``(src, dst)`` (mu,). Where a distance is zero the bearing is not
    finite: the caller checks the least distance and takes the numpy path for collisions."""
    _load()
    return _geometry(X, src, dst)


def noisy_bearings(bt: np.ndarray, sigma: float, z: np.ndarray) -> np.ndarray:
    """:func:`hmas.control.formation.common.measure_bearings3` (exp model): bearings and
    standard normal draws (3, k, m) -> noisy bearings (3, k, m)."""
    _load()
    return _noisy(bt, float(sigma), z)


def sa_law(bm, d_c, R3, c_src, c_dst, bstar3, in_lists, out_lists, S_p3, S_o3, k_c: float,
           inverse: bool):
    """The SA law of the batched loop (relative rotations ``R_i^T R_j`` from ``R3``, then
    :func:`hmas.control.formation.sa.sa_command3` and the body velocities): bearings (3, k, m),
    distances (k, m), rotations (3, 3, k, n), control edges ``c_src, c_dst`` (m,), ``b*``
    (3, m), incidence lists ``(ptr, items)`` of the incoming / outgoing edges of each agent
    (:func:`csr_lists`), selection matrices (3, 3, n) -> ``(δ_p, δ_o, v, w)`` each (3, k, n)."""
    _load()
    return _sa(bm, d_c, R3, c_src, c_dst, bstar3, in_lists[0], in_lists[1], out_lists[0],
               out_lists[1], S_p3, S_o3, float(k_c), bool(inverse))


def alpha_sums(b3, met, bstar3, groups, gsize) -> np.ndarray:
    """α and each group's α (rows) of every world (columns): the mean of ``arccos(clip(b·b*))``
    over the metric edges ``met`` of ``b3`` (3, k, mu) and over each group's subset, each sum
    in numpy's pairwise order. ``groups = (ptr, items)`` lists positions into ``met``; row 0
    must be every metric edge in order; no row longer than :data:`PAIRWISE_MAX`."""
    _load()
    return _alpha(b3, met, bstar3, groups[0], groups[1], gsize)


def settle(sums, idx, ok, B: int, threshold: float, t: float, T, K, count
           ) -> tuple[np.ndarray, bool]:
    """The settling memory's update of one sample: the rows ``sums`` (G, k) of the worlds
    ``idx`` (k,) spread to ``vals`` (G, B) (zeros elsewhere); for each world with ``ok[b]``
    every row below ``threshold`` [rad] not settled yet (``T[r, b]`` NaN) gets ``T[r, b] = t``
    and ``K[r, b] = count[b]``, then ``count[b] += 1`` (``T``, ``K``, ``count`` updated in
    place). Returns ``(vals, whether anything settled)``."""
    _load()
    return _settle(sums, idx, ok, int(B), float(threshold), float(t), T, K, count)


def step_poses(X, R3, v, w, dt: float, planar: np.ndarray) -> np.ndarray:
    """:func:`hmas.models.kinematics.step_poses3` of component-first states ``X`` (7, k, n)
    with rotations (3, 3, k, n) and body velocities (3, k, n) -> new states (7, k, n); body
    rates must be finite (the caller checks)."""
    _load()
    return _poses(X, R3, v, w, float(dt), planar)
