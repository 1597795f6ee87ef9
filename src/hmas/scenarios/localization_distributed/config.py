"""Configuration of the ``localization_distributed`` experiment (issue 17, beyond chapter 3).

:class:`DistributedConfig` is the ``[localization_distributed]`` table of
``hmas reproduce --config``, checked by :func:`hmas.scenarios.config.from_mapping`.
"""

from __future__ import annotations

from dataclasses import dataclass

from hmas.estimation.distributed import GRAPH_KINDS
from hmas.scenarios.config import MAX_RUNS, setting
from hmas.scenarios.localization.config import SCENARIOS, TARGET

__all__ = ["DistributedConfig", "QUICK", "STREAM", "ACTIVE_START", "SCENARIOS", "TARGET",
           "SMALL_GRAPHS"]

STREAM = 17
"""``derive_seed`` stream of this experiment."""

SMALL_GRAPHS = ("complete", "path")
"""Graphs on the 3 seekers of S_a, S_b, S_c (a ring of 3 is complete; a path is the only
connected sparse graph)."""

ACTIVE_START = SCENARIOS["S_a"] + ((-15.0, -3.0, 0.0), (-15.0, 0.0, 1.0), (-15.0, 1.5, 1.5))
"""Six seekers [m] on the side of S_a (poor geometry to start from) for the active-sensing
comparison."""


@dataclass(frozen=True)
class DistributedConfig:
    """``[localization_distributed]``: distributed vs centralized IWLS and active sensing."""

    runs: int = setting(20, minimum=2, maximum=MAX_RUNS,
                        doc="Monte Carlo trials per case (graph x n)")
    sigma_deg: float = setting(1.0, minimum=0.0, exclusive_minimum=True, maximum=180.0,
                               doc="bearing noise standard deviation [deg]")
    n_seekers: list = setting([20, 50, 100], minimum=4, item_type=int, min_length=1,
                              doc="team sizes on the sphere shell (besides S_a, S_b, S_c)")
    graphs: list = setting(["ring", "knn", "random_geometric", "complete"],
                           item_choices=GRAPH_KINDS, doc="graphs of the larger teams")
    shell_radius_m: float = setting(15.0, minimum=0.0, exclusive_minimum=True,
                                    doc="seekers drawn uniformly on a sphere of this radius "
                                        "around the target [m]")
    knn_k: int = setting(4, minimum=1, doc="neighbours per seeker of the knn graph")
    radio_range_m: float = setting(18.0, minimum=0.0, exclusive_minimum=True,
                                   doc="range of the random_geometric graph [m]")
    blind_fraction: float = setting(0.25, minimum=0.0, maximum=0.9,
                                    doc="partial-sensing cases (first team size, ring and "
                                        "complete graphs): each seeker misses the target "
                                        "with this probability and only relays")
    rounds: int = setting(30, minimum=1, doc="consensus rounds per sum (fixed, so the "
                                             "difference to the centralized estimate shows "
                                             "the graph's connectivity)")
    eps: float = setting(1e-4, minimum=0.0, exclusive_minimum=True,
                         doc="Algorithm 1 stopping threshold [m]")
    max_iter: int = setting(50, minimum=1, doc="Algorithm 1 iteration cap")
    active_graph: str = setting("ring", choices=GRAPH_KINDS,
                                doc="graph of the six seekers in the active-sensing comparison")
    active_duration: float = setting(15.0, minimum=0.0, exclusive_minimum=True,
                                     doc="active-sensing simulated time [s]")
    active_gain: float = setting(0.002, minimum=0.0, exclusive_minimum=True,
                                 doc="k of (3.21) [-]")
    active_consensus_tol: float = setting(1e-6, minimum=0.0, exclusive_minimum=True,
                                          maximum=0.5, doc="relative consensus error ρ^r of "
                                                           "the distributed loop's rounds")


QUICK = {"runs": 3, "n_seekers": [20, 30], "active_duration": 4.0}
"""``--quick`` overrides."""
