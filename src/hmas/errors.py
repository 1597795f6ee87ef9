"""Typed exceptions of hmas.

Every error raised on bad user input derives from :class:`HmasError`, so a caller (or the
CLI, which turns it into one line on stderr and exit code 2) can catch them all at once.
Messages say what was wrong and what is accepted.
"""

from __future__ import annotations

__all__ = [
    "HmasError",
    "InvalidConfigError",
    "InvalidInputError",
    "DegenerateGeometryError",
    "NotRigidError",
    "DisconnectedGraphError",
    "InfeasibleShapeError",
    "SolverError",
    "BackendUnavailableError",
    "MeasurementError",
    "StoreError",
]


class HmasError(Exception):
    """Base class of every error hmas raises on purpose."""


class InvalidConfigError(HmasError, ValueError):
    """A configuration (file, dict or option) has an unknown key, a wrong type or value."""


class InvalidInputError(HmasError, ValueError):
    """An array argument has the wrong shape, contains NaN/inf, or is out of range."""


class DegenerateGeometryError(HmasError, ValueError):
    """A geometry the maths cannot handle: coincident agents, collinear bearings, ..."""


class NotRigidError(HmasError):
    """A framework that must be infinitesimally bearing rigid is not."""


class DisconnectedGraphError(HmasError, ValueError):
    """A sensing graph that must be connected is not."""


class InfeasibleShapeError(HmasError, ValueError):
    """A desired formation shape that no configuration realises."""


class SolverError(HmasError, RuntimeError):
    """A numerical solver failed in a way the caller asked to be told about."""


class BackendUnavailableError(HmasError, RuntimeError):
    """An optional backend (acados, CasADi plugin, Dask, ...) is not installed or not usable."""


class MeasurementError(HmasError, ValueError):
    """A measurement is NaN, zero-length, or otherwise unusable."""


class StoreError(InvalidConfigError):
    """A results store cannot be read or written (damaged file, full disk, read-only folder).

    The runs committed before the fault stay in the database; fix the cause (or give another
    path) and resume.
    """
