"""Presentation of the experiments: their figures and comparison rows, from stored files only.

An experiment (:mod:`hmas.scenarios`) computes and writes ``results.json`` (and the trace files
its figures read, e.g. ``traces.json``); it draws nothing and evaluates nothing. Its presenter,
the module :data:`PRESENTER_MODULES` names (imported on first use, like
:data:`hmas.scenarios.registry.EXPERIMENT_MODULES`), has two functions:

``figures(results: dict, out: Path) -> list[Path]``
    Draws the figures from the stored ``results`` and the files under ``out`` (never by
    re-running anything) into ``out``; returns the written files. The caller chooses the
    matplotlib backend.
``section(results: dict, out: Path) -> hmas.report.comparison.Section``
    The report section: the declared comparison rows (verdicts are
    :func:`hmas.report.verdicts.evaluate`'s), the figure files, the text.

``hmas reproduce`` calls :func:`draw_figures` after an experiment's ``run`` returned: the results
are on disk before any figure is drawn, so a figure that fails never loses them.
:func:`hmas.report.build.build_report` takes each section from :func:`section`. An experiment
without a presenter (a user's own, a toy in a test) still works through its registry entry:
``Experiment.report`` gives its section and the ``figures`` callback of
:func:`hmas.scenarios.registry.config_run` draws inside its ``run``.
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path
from types import ModuleType
from typing import Any

from hmas.scenarios.registry import get_experiment, write_results

__all__ = ["PRESENTER_MODULES", "presenter", "draw_figures", "section"]

PRESENTER_MODULES: dict[str, str] = {
    "formation": "hmas.report.experiments.formation",
    "localization": "hmas.report.experiments.localization",
    "tilting": "hmas.report.experiments.tilting",
    "landing": "hmas.report.experiments.landing",
    "localization_distributed": "hmas.report.experiments.localization_distributed",
    "localization_moving": "hmas.report.experiments.localization_moving",
    "formation_autonomous": "hmas.report.experiments.formation_autonomous",
    "landing_outdoor": "hmas.report.experiments.landing_outdoor",
}
"""Experiment name -> module of its presenter (``figures`` and ``section``)."""


def presenter(name: str) -> ModuleType | None:
    """The presenter module of experiment ``name`` (imported on first use), None if it has
    none (then its registry entry's ``report`` builds the section)."""
    mod = PRESENTER_MODULES.get(name)
    return None if mod is None else importlib.import_module(mod)


def draw_figures(name: str, out: Path, indent: int = 2) -> list[str] | None:
    """Draw the figures of experiment ``name`` from its stored ``out / "results.json"`` and
    rewrite that file with ``"figures"`` set to their names (atomically,
    :func:`hmas.scenarios.registry.write_results`, JSON indent ``indent``).

    Parameters
    ----------
    name : str
        Experiment name.
    out : Path
        The experiment's folder (``results.json`` and the trace files the figures read).
    indent : int
        JSON indent of the rewritten ``results.json`` (the experiment's ``results_indent``).

    Returns
    -------
    list of str or None
        The figure file names; None (nothing drawn, nothing rewritten) if ``name`` has no
        presenter.

    Raises
    ------
    Exception
        Whatever the figures raise; ``results.json`` is then left as it was.
    """
    pres = presenter(name)
    if pres is None:
        return None
    out = Path(out)
    results = json.loads((out / "results.json").read_text())
    results["figures"] = [Path(f).name for f in pres.figures(dict(results), out)]
    write_results(out, results, indent)
    return results["figures"]


def section(name: str, results: dict, out: Path) -> Any:
    """The report section of experiment ``name`` from its stored ``results``: its presenter's
    ``section``, else its registry entry's ``report``; None if it has neither."""
    pres = presenter(name)
    if pres is not None:
        return pres.section(results, Path(out))
    report = get_experiment(name).report
    return None if report is None else report(results, Path(out))
