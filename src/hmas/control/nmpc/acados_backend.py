"""acados backend (``SQP_RTI`` + ``PARTIAL_CONDENSING_HPIPM``): not available yet."""

from __future__ import annotations

from hmas.control.nmpc._base import NmpcSolver
from hmas.errors import BackendUnavailableError

__all__ = ["AcadosSolver", "acados_available"]


def acados_available() -> tuple[bool, str]:
    """``(True, "ok")`` when acados can be used here, else ``(False, reason and fix)``."""
    return False, "the acados backend is not implemented yet in this version of hmas"


class AcadosSolver(NmpcSolver):
    """Placeholder: raises :class:`BackendUnavailableError`."""

    backend = "acados"

    def __init__(self, desc, cache_dir=None, options=None):
        raise BackendUnavailableError(acados_available()[1])
