"""Configuration of the tilting experiment (thesis §4.4, Tables 4.4-4.5): one frozen dataclass.

Every cell of Tables 4.4-4.5 is one closed-loop run (:mod:`hmas.sim.systems.tilting`). The
primary accurate-model ``variant`` runs every cell; each other name of ``variants`` runs the
cells of ``variant_tables`` for ``variant_controllers`` (errata: rotor-model conservation).
"""

from __future__ import annotations

from dataclasses import dataclass

from hmas.errors import InvalidConfigError
from hmas.scenarios.config import setting

__all__ = ["TiltingConfig", "QUICK", "VARIANT_NAMES", "CONTROLLERS", "TRAJ_IDS", "THESIS_WINDOW"]

VARIANT_NAMES = ("physical", "thesis")
"""Accurate-model variants (mirrors :data:`hmas.models.tilting.accurate.VARIANTS`)."""
CONTROLLERS = ("NMPC", "FL")
TRAJ_IDS = (1, 2, 3, 4, 5, 6)
THESIS_WINDOW = (5.0, 20.0)
"""Error window of Tables 4.4-4.5 [s] (errors averaged over 5-20 s of a 20 s run)."""


@dataclass(frozen=True)
class TiltingConfig:
    """Settings of ``hmas reproduce tilting`` (``[tilting]`` table of a ``--config`` file)."""

    params: str = setting("authors_code", choices=("authors_code", "thesis_text"),
                          doc="parameter set of plant and controllers")
    variant: str = setting("physical", choices=VARIANT_NAMES,
                           doc="primary accurate-model variant (runs every cell)")
    variants: list = setting(["physical", "thesis"], item_choices=VARIANT_NAMES,
                             doc="other variants run on variant_tables / variant_controllers")
    variant_tables: list = setting(["table_4_4", "table_4_5"],
                                   item_choices=("table_4_4", "table_4_5"),
                                   doc="tables the other variants run")
    variant_controllers: list = setting(["NMPC", "FL"], item_choices=CONTROLLERS,
                                        doc="controllers the other variants run")
    backend: str = setting("auto", choices=("auto", "casadi", "acados", "ipopt"),
                           doc="NMPC backend")
    codegen: bool = setting(True, doc="CasADi NMPC (backend casadi, or auto without acados): "
                                      "QP data compiled to C (the same bits, faster); "
                                      "each problem compiles once into the cache")
    duration_s: float = setting(20.0, minimum=0.0, exclusive_minimum=True,
                                doc="simulated time per run [s]")
    t_start_s: float = setting(5.0, minimum=0.0, doc="start of the error window [s]")
    trajectories: list = setting([1, 2, 3, 4, 5, 6], item_choices=TRAJ_IDS,
                                 doc="Table 4.4 trajectory ids")
    controllers: list = setting(["NMPC", "FL"], item_choices=CONTROLLERS, doc="controllers")
    extended_N: list = setting([50, 60], minimum=1, item_type=int,
                               doc="NMPCe horizons (Table 4.4)")
    extended_ids: list = setting([6], item_choices=TRAJ_IDS, doc="NMPCe trajectory ids")
    extended_weights: list = setting(["authors_repo", "terminal_authors_repo"],
                                     item_choices=("table_4_3", "authors_repo",
                                                   "terminal_authors_repo"),
                                     doc="extra NMPC weights of the NMPCe cells, terminal_*: "
                                         "terminal cost only (fidelity question 1)")
    mismatch_traj: int = setting(2, choices=TRAJ_IDS, doc="Table 4.5 trajectory id")
    mismatch_pct: list = setting([5, 10, 15, 20], minimum=-100.0, exclusive_minimum=True,
                                 item_type=float,
                                 doc="plant parameter errors [%] (> -100: a positive mass)")
    mismatch_params: list = setting(["m_b", "k_m"], item_choices=("m_b", "k_m"),
                                    doc="mismatched plant parameters")
    N: int = setting(30, minimum=1, doc="NMPC horizon")
    fl_period_s: float = setting(0.001, minimum=0.0, exclusive_minimum=True,
                                 doc="FL period [s] (a multiple of the 1 ms plant step)")
    rotor_feedback: str = setting("command", choices=("command", "measured"),
                                  doc="rotor state read by the NMPC")
    nmpc_weights: str = setting("table_4_3", choices=("table_4_3", "authors_repo"),
                                doc="NMPC weight set")
    trace_period_s: float = setting(0.02, minimum=0.0, exclusive_minimum=True,
                                    doc="period of the stored traces [s]")
    allocation: bool = setting(True, doc="run the §4.2.1 allocation comparison")
    fl_batch: int = setting(16, minimum=1, doc="FL cells simulated together as batched worlds "
                                               "in one campaign run (1: one run per cell; "
                                               "the results are the same)")

    def check(self) -> None:
        """Cross-key constraint: the error window lies inside the run."""
        if not self.t_start_s < self.duration_s:
            raise InvalidConfigError(f"tilting.t_start_s: must be < duration_s "
                                     f"({self.duration_s}), got {self.t_start_s}")

    def variant_order(self) -> list[str]:
        """The primary variant, then the other names of ``variants`` (duplicates dropped)."""
        return list(dict.fromkeys([self.variant, *self.variants]))

    @property
    def thesis_window(self) -> bool:
        """True when the run uses the window of Tables 4.4-4.5 (20 s runs, errors over 5-20 s)."""
        return (self.t_start_s, self.duration_s) == THESIS_WINDOW


QUICK = {
    "duration_s": 8.0,
    "t_start_s": 4.0,
    "trajectories": [1, 2, 3],
    "extended_N": [],
    "mismatch_pct": [20],
    "mismatch_params": ["m_b", "k_m"],
    "variants": ["physical", "thesis"],
    "variant_tables": ["table_4_4"],
    "variant_controllers": ["NMPC"],
}
"""``--quick``: 8 s runs on trajectories 1-3 and the +20 % mismatches; the thesis variant on
the NMPC cells of Table 4.4 only (to show how much of the attitude gap the rotor terms make)."""
