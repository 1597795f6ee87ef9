"""SA gradient law from the generalized (bearing + distance) rigidity matrix.

With distance measurements on some control edges, the gradient of
``V = ½ ‖b_G - b*_G‖² + ½ k_d Σ_{(i,j) ∈ D} (ln d_ij - ln d*_ij)²`` along the generalized
matrix of :func:`hmas.rigidity.mixed.mixed_rigidity_matrix` (bearing rows (2.24), distance rows
``∂ ln d / ∂δ``) gives ``δ = k_c (B_G^T b*_G - k_d J_D^T (ln d - ln d*))``: the SA law (2.13)
plus, per distance edge ``(i, j)`` with error ``e = ln(d_ij / d*_ij)``,

    δ_p,i += k_c k_d (e / d_ij) S_p,i^T b_ij
    δ_p,j -= k_c k_d (e / d_ij) S_p,j^T R_j^T R_i b_ij

(``b_ij`` measured by ``i`` in its frame, ``R_i^T R_j`` as for the SA law). The distance term
fixes the scale that bearings leave free; ``k_d`` is dimensionless (both terms scale as
1 / length).
"""

from __future__ import annotations

import numpy as np

from hmas.control.formation.sa import FormationCommand, SAController, SAParams
from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.models.kinematics import commands_to_body
from hmas.rigidity.framework import GeneralizedFramework
from hmas.rigidity.matrix import bearings

__all__ = ["GeneralizedSAController"]


class GeneralizedSAController(SAController):
    """The SA law with distance terms on some control edges (module docstring).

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
    """

    def __init__(self, desired: GeneralizedFramework, distance_edges, params: SAParams | None
                 = None, k_d: float = 1.0) -> None:
        if not (np.isfinite(k_d) and k_d >= 0):
            raise InvalidConfigError(f"k_d must be finite and >= 0, got {k_d!r}")
        super().__init__(desired.graph, desired.actuation, bearings(desired), params)
        k = np.asarray(distance_edges, dtype=np.int64).reshape(-1)
        if k.size and (k.min() < 0 or k.max() >= self.graph.m or len(np.unique(k)) != k.size):
            raise InvalidInputError(
                f"distance_edges must be distinct edge indices in 0..{self.graph.m - 1}")
        self.k_dist = k
        e = self.graph.edges[k]
        self.d_star = np.linalg.norm(desired.positions[e[:, 1]] - desired.positions[e[:, 0]],
                                     axis=1)
        self.k_d = float(k_d)

    def command(self, b_meas: np.ndarray, distances: np.ndarray, rel_rot: np.ndarray
                ) -> FormationCommand:
        """Commands from measured bearings (m, 3), distances (m,) and ``R_i^T R_j``."""
        base = super().command(b_meas, distances, rel_rot)
        if self.k_dist.size == 0 or self.k_d == 0.0:
            return base
        k = self.k_dist
        sel = self.sel
        i, j = self.graph.edges[k, 0], self.graph.edges[k, 1]
        d = np.asarray(distances, dtype=float)[k]
        b = np.asarray(b_meas, dtype=float)[k]
        gain = self.params.k_c * self.k_d * np.log(d / self.d_star) / d
        # b in j's frame: (R_i^T R_j)^T b = R_j^T R_i b
        bj = np.einsum("kji,kj->ki", np.asarray(rel_rot, dtype=float)[k], b)
        dp = base.delta_p.copy()
        np.add.at(dp, i, gain[:, None] * np.einsum("kji,kj->ki", sel.S_p[i], b))
        np.add.at(dp, j, -gain[:, None] * np.einsum("kji,kj->ki", sel.S_p[j], bj))
        v, w = commands_to_body(sel, dp, base.delta_o)
        return FormationCommand(dp, base.delta_o, v, w)

    def step_batch(self, *args, **kwargs):
        """Not available: the batched closed loop would skip the distance terms."""
        raise InvalidConfigError("GeneralizedSAController has no batched step; run the worlds "
                                 "one by one (hmas.sim.systems.formation.simulate)")
