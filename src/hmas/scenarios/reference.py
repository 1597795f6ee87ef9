"""The thesis reference values of the experiments, as printed (``hmas/data/
thesis_reference.toml``). A declaration of the experiments: an experiment may store them in
its results (``"thesis"``), and its comparison rows (:mod:`hmas.report.experiments`) read them
beside the stored results."""

from __future__ import annotations

import copy
import sys
from functools import cache
from importlib import resources

from hmas.errors import InvalidInputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["thesis_values"]


@cache
def _reference() -> dict:
    return tomllib.loads((resources.files("hmas") / "data" / "thesis_reference.toml")
                         .read_text(encoding="utf-8"))


def thesis_values(experiment: str) -> dict:
    """The thesis reference values of ``experiment`` as printed (``hmas/data/
    thesis_reference.toml``: strings keep the printed digits, ``"-"`` a cell printed '-'; each
    table there cites its table or figure of the thesis). A fresh copy on every call.

    Raises
    ------
    InvalidInputError
        If the file has no table for ``experiment`` (the message lists the tables).
    """
    if experiment not in _reference():
        raise InvalidInputError(f"no thesis reference values for {experiment!r}; accepted: "
                                f"{', '.join(_reference())}")
    return copy.deepcopy(_reference()[experiment])
