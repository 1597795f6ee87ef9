"""SA gradient law from the generalized (bearing + distance + angle) rigidity matrix.

With distance measurements on some control edges and angle measurements between pairs of
control edges that leave the same agent, the gradient of

    V = ½ ‖b_G - b*_G‖² + ½ k_d Σ_{(i,j) ∈ D} (ln d_ij - ln d*_ij)²
        + ½ k_a Σ_{(i,j,k) ∈ A} (θ_ijk - θ*_ijk)²

along the generalized matrix of :func:`hmas.rigidity.mixed.mixed_rigidity_matrix` (bearing
rows (2.24), distance rows ``∂ ln d / ∂δ``, angle rows ``∂θ / ∂δ``) gives
``δ = -k_c ∂V/∂δ = k_c (B_G^T b*_G - k_d J_D^T (ln d - ln d*) - k_a J_A^T (θ - θ*))``
(``B_G^T b_G = 0``, so the bearing part is the SA law (2.13) with its default ``1 / d``
weights). Per distance edge ``(i, j)`` with error ``e = ln(d_ij / d*_ij)``:

    δ_p,i += k_c k_d (e / d_ij) S_p,i^T b_ij
    δ_p,j -= k_c k_d (e / d_ij) S_p,j^T R_j^T R_i b_ij

(``b_ij`` measured by ``i`` in its frame, ``R_i^T R_j`` as for the SA law). Per angle
``θ_ijk`` between the bearings ``b_1 = b_ij``, ``b_2 = b_ik`` measured by ``i``
(``c = b_1 · b_2``, ``s = ‖b_1 × b_2‖``, error ``e = θ - θ*``), with the gradients of ``θ``
in ``i``'s frame ``γ_j = -(b_2 - c b_1) / (d_ij s)``, ``γ_k = -(b_1 - c b_2) / (d_ik s)``,
``γ_i = -(γ_j + γ_k)``:

    δ_p,a -= k_c k_a e S_p,a^T (R_i^T R_a)^T γ_a,    a ∈ {i, j, k}.

The distance term fixes the scale that bearings leave free; ``k_d`` and ``k_a`` are
dimensionless (every term scales as 1 / length).
"""

from __future__ import annotations

import numpy as np

from hmas.control.formation.sa import FormationCommand, SAController, SAParams
from hmas.errors import DegenerateGeometryError, InvalidConfigError, InvalidInputError
from hmas.models.kinematics import commands_to_body
from hmas.rigidity.framework import GeneralizedFramework
from hmas.rigidity.matrix import bearings

__all__ = ["GeneralizedSAController", "angle_gradients"]


def angle_gradients(b1: np.ndarray, b2: np.ndarray, d1: np.ndarray, d2: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Angles ``θ = atan2(‖b1 × b2‖, b1 · b2)`` (k,) [rad] and their gradients (k, 3) with
    respect to the positions of ``i``, ``j``, ``k`` [rad/m], in the frame of ``b1``, ``b2``.

    Parameters
    ----------
    b1, b2 : ndarray, shape (k, 3)
        Unit bearings from ``i`` to ``j`` and to ``k``.
    d1, d2 : ndarray, shape (k,)
        Distances ``d_ij``, ``d_ik`` [m].

    Raises
    ------
    DegenerateGeometryError
        When ``b1`` and ``b2`` are parallel (the angle is not differentiable).
    """
    c = np.einsum("ki,ki->k", b1, b2)
    s = np.linalg.norm(np.cross(b1, b2), axis=1)
    if np.any(s <= 1e-9):
        k = int(np.flatnonzero(s <= 1e-9)[0])
        raise DegenerateGeometryError(
            f"angle term {k}: the two bearings are parallel (angle 0 or pi), where the angle "
            "is not differentiable")
    gj = -(b2 - c[:, None] * b1) / (d1 * s)[:, None]
    gk = -(b1 - c[:, None] * b2) / (d2 * s)[:, None]
    return np.arctan2(s, c), -(gj + gk), gj, gk


class GeneralizedSAController(SAController):
    """The SA law with distance and angle terms on some control edges (module docstring).

    Parameters
    ----------
    desired : GeneralizedFramework
        Desired formation ``x*`` (its graph is the control graph).
    distance_edges : array_like of int, shape (k,)
        Indices into ``desired.graph.edges`` of the edges that also measure a distance.
    params : SAParams, optional
        ``k_c`` and the bearing weight of the SA law.
    k_d : float
        Weight of the distance term (dimensionless, >= 0; 0 gives the SA law).
    angle_edges : array_like of int, shape (k_a, 2), optional
        Pairs ``(e1, e2)`` of edge indices with the same measuring agent ``i``,
        ``e1 = (i, j)``, ``e2 = (i, k)``: agent ``i`` also uses the angle ``θ_ijk``.
    k_a : float
        Weight of the angle term (dimensionless, >= 0).
    """

    def __init__(self, desired: GeneralizedFramework, distance_edges, params: SAParams | None
                 = None, k_d: float = 1.0, angle_edges=(), k_a: float = 1.0) -> None:
        for name, w in (("k_d", k_d), ("k_a", k_a)):
            if isinstance(w, bool) or not isinstance(w, (int, float)) or not (
                    np.isfinite(w) and w >= 0):
                raise InvalidConfigError(f"{name} must be a finite number >= 0, got {w!r}")
        super().__init__(desired.graph, desired.actuation, bearings(desired), params)
        if self.params.scaling != "inverse":
            raise InvalidConfigError(
                "GeneralizedSAController is the gradient law of the generalized matrix, whose "
                f"bearing part has the 1/d weights: scaling must be 'inverse', got "
                f"{self.params.scaling!r}")
        m = self.graph.m
        k = np.asarray(distance_edges, dtype=np.int64).reshape(-1)
        if k.size and (k.min() < 0 or k.max() >= m or len(np.unique(k)) != k.size):
            raise InvalidInputError(
                f"distance_edges must be distinct edge indices in 0..{m - 1}")
        self.k_dist = k
        e = self.graph.edges
        p = desired.positions
        self.d_star = np.linalg.norm(p[e[k, 1]] - p[e[k, 0]], axis=1)
        self.k_d = float(k_d)
        a = np.asarray(angle_edges, dtype=np.int64).reshape(-1, 2) if np.size(
            angle_edges) else np.zeros((0, 2), dtype=np.int64)
        if a.size and (a.min() < 0 or a.max() >= m):
            raise InvalidInputError(f"angle_edges must be pairs of edge indices in 0..{m - 1}")
        bad = np.flatnonzero((e[a[:, 0], 0] != e[a[:, 1], 0]) | (a[:, 0] == a[:, 1]))
        if bad.size:
            raise InvalidInputError(
                f"angle_edges[{int(bad[0])}] = {a[bad[0]].tolist()}: an angle needs two "
                "different edges (i, j), (i, k) measured by the same agent i")
        self.angle_pairs = a
        bs = bearings(desired)
        d_all = np.linalg.norm(p[e[:, 1]] - p[e[:, 0]], axis=1)
        self.theta_star = (angle_gradients(bs[a[:, 0]], bs[a[:, 1]], d_all[a[:, 0]],
                                           d_all[a[:, 1]])[0] if len(a) else np.zeros(0))
        self.k_a = float(k_a)

    def potential(self, b_meas: np.ndarray, distances: np.ndarray) -> float:
        """``V`` of the module docstring from bearings (m, 3) and distances (m,) [m]."""
        b = np.asarray(b_meas, dtype=float)
        d = np.asarray(distances, dtype=float)
        v = 0.5 * float(np.sum((b - self.b_star) ** 2))
        v += 0.5 * self.k_d * float(np.sum(np.log(d[self.k_dist] / self.d_star) ** 2))
        a = self.angle_pairs
        if len(a):
            th = angle_gradients(b[a[:, 0]], b[a[:, 1]], d[a[:, 0]], d[a[:, 1]])[0]
            v += 0.5 * self.k_a * float(np.sum((th - self.theta_star) ** 2))
        return v

    def command(self, b_meas: np.ndarray, distances: np.ndarray, rel_rot: np.ndarray
                ) -> FormationCommand:
        """Commands from measured bearings (m, 3), distances (m,) and ``R_i^T R_j``."""
        base = super().command(b_meas, distances, rel_rot)
        use_d = self.k_dist.size and self.k_d != 0.0
        use_a = len(self.angle_pairs) and self.k_a != 0.0
        if not use_d and not use_a:
            return base
        sel = self.sel
        edges = self.graph.edges
        b_all = np.asarray(b_meas, dtype=float)
        d_all = np.asarray(distances, dtype=float)
        rr = np.asarray(rel_rot, dtype=float)
        dp = base.delta_p.copy()
        if use_d:
            k = self.k_dist
            i, j = edges[k, 0], edges[k, 1]
            d, b = d_all[k], b_all[k]
            gain = self.params.k_c * self.k_d * np.log(d / self.d_star) / d
            # b in j's frame: (R_i^T R_j)^T b = R_j^T R_i b
            bj = np.einsum("kji,kj->ki", rr[k], b)
            np.add.at(dp, i, gain[:, None] * np.einsum("kji,kj->ki", sel.S_p[i], b))
            np.add.at(dp, j, -gain[:, None] * np.einsum("kji,kj->ki", sel.S_p[j], bj))
        if use_a:
            e1, e2 = self.angle_pairs[:, 0], self.angle_pairs[:, 1]
            th, gi, gj, gk = angle_gradients(b_all[e1], b_all[e2], d_all[e1], d_all[e2])
            gain = -self.params.k_c * self.k_a * (th - self.theta_star)
            i, j, kk = edges[e1, 0], edges[e1, 1], edges[e2, 1]
            for agents, g, rot in ((i, gi, None), (j, gj, rr[e1]), (kk, gk, rr[e2])):
                ga = g if rot is None else np.einsum("kji,kj->ki", rot, g)
                np.add.at(dp, agents,
                          gain[:, None] * np.einsum("kji,kj->ki", sel.S_p[agents], ga))
        v, w = commands_to_body(sel, dp, base.delta_o)
        return FormationCommand(dp, base.delta_o, v, w)

    def step_batch(self, *args, **kwargs):
        """Not available: the batched closed loop would skip the distance and angle terms."""
        raise InvalidConfigError("GeneralizedSAController has no batched step; run the worlds "
                                 "one by one (hmas.sim.systems.formation.simulate)")
