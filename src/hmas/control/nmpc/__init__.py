"""NMPC: a solver-independent problem description and backends that build solvers from it.

The backends (``casadi`` RTI with HPIPM, ``acados`` SQP_RTI, ``ipopt`` reference) live in
this package; :func:`build_solver` picks one (``auto``: acados when importable).
"""

from hmas.control.nmpc.problem import NmpcStep, OcpDescription

__all__ = ["NmpcStep", "OcpDescription"]
