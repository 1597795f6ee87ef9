"""Controllers: formation laws, active sensing, PID, feedback linearization, NMPC.

Light, NumPy-only controllers are re-exported here; the NMPC-based ones (tilting, landing)
need CasADi and are imported from their subpackages (``hmas.control.tilting``,
``hmas.control.landing``, ``hmas.control.nmpc``).
"""

from hmas.control.active_sensing import REWARDS, active_sensing_control

__all__ = ["REWARDS", "active_sensing_control"]
