"""Registry of the thesis experiments reproduced by ``hmas reproduce NAME``.

Each experiment module in :data:`EXPERIMENT_MODULES` calls :func:`register` at import time
with an :class:`Experiment`. The CLI and the report only talk to this registry, so adding
an experiment never touches ``cli.py``.

Contract of an experiment
-------------------------
``run(ctx: ExperimentContext) -> dict``
    Runs the experiment (through :func:`hmas.campaign.run_campaign` for Monte Carlo parts),
    writes ``ctx.out / "results.json"`` (and any trace files the figures read, e.g.
    ``traces.json``) and returns the results dict (the same content as ``results.json``).
    It draws nothing: the figures and the comparison rows of the registered experiments are
    the presentation layer's (:mod:`hmas.report.experiments`), drawn by ``hmas reproduce``
    from the stored files after ``run`` returned, so a figure that fails never loses the
    results.
``report(results: dict, out: Path) -> hmas.report.comparison.Section`` (optional)
    For an experiment without a presenter in :mod:`hmas.report.experiments` (a user's own, a
    toy in a test): builds its report section from stored results only.
``defaults`` / ``quick``
    Default configuration (key -> value; the types of the defaults are the accepted types)
    and the overrides applied by ``--quick``. Floats (and the numbers of lists whose defaults
    are numbers) must be finite.
``check(config: dict) -> None`` (optional)
    Checks of values (ranges, choices) on the merged configuration; raises
    :class:`~hmas.errors.InvalidConfigError` naming the key and the accepted values. It runs
    before anything is created, so ``hmas reproduce`` stops with exit code 2.
``results_indent``
    JSON indent of ``results.json`` (kept when ``hmas reproduce`` adds the figure names).

Most experiments are registered with :func:`register_config`: the settings are one frozen
dataclass (defaults and checks derived from it), and ``run`` is either given or built by
:func:`config_run` from ``compute(cfg, ctx) -> results`` (check, compute, write
``results.json`` with :func:`write_results`). A user's experiment without a presenter may also
give ``figures(cfg, results, out)`` there; its figures are then drawn inside ``run``.

Failed runs
-----------
``hmas reproduce`` counts the failed runs of every :func:`hmas.campaign.run_campaign` call made
inside ``run`` by itself (:func:`hmas.campaign.record_campaigns`), so an experiment needs to do
nothing for its failures to be counted and for the command to exit non-zero. An experiment may
also put an integer ``"failed_runs"`` in its results (e.g. runs it discarded itself); the larger
of the two counts is reported. A ``run`` that raises marks the experiment as failed (the
traceback is written to ``<out>/<name>/error.txt``) and the other experiments still run.

Experiments outside :data:`EXPERIMENT_MODULES` (e.g. a toy experiment in a test, or a user's
own) may be registered with :func:`register` and are then run by name and by ``all``.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hmas.campaign.stats import is_finite, is_real
from hmas.errors import InvalidConfigError

__all__ = [
    "EXPERIMENT_MODULES",
    "Experiment",
    "ExperimentContext",
    "register",
    "register_config",
    "config_run",
    "write_results",
    "unregister",
    "get_experiment",
    "available_experiments",
    "known_experiments",
    "validate_config",
]

EXPERIMENT_MODULES: dict[str, str] = {
    "formation": "hmas.scenarios.formation",
    "localization": "hmas.scenarios.localization",
    "tilting": "hmas.scenarios.tilting",
    "landing": "hmas.scenarios.landing",
    "localization_distributed": "hmas.scenarios.localization_distributed",
    "localization_moving": "hmas.scenarios.localization_moving",
    "formation_autonomous": "hmas.scenarios.formation_autonomous",
    "landing_outdoor": "hmas.scenarios.landing_outdoor",
}
"""Experiment name -> module that registers it (in thesis chapter order)."""


@dataclass(frozen=True)
class ExperimentContext:
    """Everything an experiment's ``run`` receives.

    Attributes
    ----------
    out : Path
        Output directory of this experiment (exists).
    config : dict
        Validated configuration (defaults, then ``--quick`` overrides, then the user's file).
    seed : int
        Campaign seed; derive per-run seeds with :func:`hmas.campaign.derive_seed`.
    quick : bool
        ``--quick`` was given.
    campaign : Any
        :class:`hmas.campaign.CampaignOptions` (workers, backend, address, resume).
    """

    out: Path
    config: dict
    seed: int
    quick: bool
    campaign: Any


@dataclass(frozen=True)
class Experiment:
    """A reproducible thesis experiment (see module docstring)."""

    name: str
    title: str
    run: Callable[[ExperimentContext], dict]
    report: Callable[[dict, Path], Any] | None = None
    defaults: Mapping[str, Any] = field(default_factory=dict)
    quick: Mapping[str, Any] = field(default_factory=dict)
    chapter: str = ""
    check: Callable[[dict], None] | None = None
    results_indent: int = 2


_REGISTRY: dict[str, Experiment] = {}
_IMPORT_ERRORS: dict[str, str] = {}


def register(exp: Experiment) -> Experiment:
    """Add an experiment to the registry (called by the experiment modules)."""
    if not isinstance(exp, Experiment):
        raise InvalidConfigError(f"register() takes an Experiment, got {type(exp).__name__}")
    if not exp.name or exp.name == "all" or "/" in exp.name:
        raise InvalidConfigError(f"invalid experiment name {exp.name!r}")
    _REGISTRY[exp.name] = exp
    return exp


def register_config(name: str, title: str, config_cls: type, *,
                    run: Callable[[ExperimentContext], dict] | None = None,
                    report: Callable[[dict, Path], Any] | None, quick: Mapping[str, Any],
                    chapter: str, compute: Callable[[Any, ExperimentContext], dict] | None = None,
                    figures: Callable[[Any, dict, Path], list] | None = None,
                    indent: int = 2) -> Experiment:
    """Register an experiment whose settings are the frozen dataclass ``config_cls`` (the one
    dialect of :mod:`hmas.scenarios.config`): its defaults are the dataclass' defaults and a
    configuration is checked by :func:`hmas.scenarios.config.from_mapping`.

    Give either ``run`` (the whole :class:`Experiment` ``run``) or ``compute`` (and, for an
    experiment without a presenter in :mod:`hmas.report.experiments`, optionally ``figures``)
    for the usual shape, :func:`config_run`: check, compute, (draw,) write ``results.json``
    with JSON indent ``indent`` (also the entry's ``results_indent``).

    Returns
    -------
    Experiment
        The registered entry (its ``defaults`` is the experiment's default table).
    """
    from hmas.scenarios.config import from_mapping, to_dict

    if (run is None) == (compute is None):
        raise InvalidConfigError(f"register_config({name!r}): give exactly one of run, compute")
    if run is None:
        run = config_run(config_cls, name, compute, figures, indent)
    return register(Experiment(
        name=name, title=title, run=run, report=report, defaults=to_dict(config_cls()),
        quick=quick, chapter=chapter, check=lambda c: from_mapping(config_cls, c, name),
        results_indent=indent))


def config_run(config_cls: type, name: str, compute: Callable[[Any, ExperimentContext], dict],
               figures: Callable[[Any, dict, Path], list] | None = None,
               indent: int = 2) -> Callable[[ExperimentContext], dict]:
    """The ``run`` of an experiment of the usual shape.

    The returned ``run(ctx)`` checks ``ctx.config`` into ``cfg = config_cls(...)``
    (:func:`hmas.scenarios.config.from_mapping`), calls ``results = compute(cfg, ctx)``, sets
    ``results["figures"]`` (``[]``; with ``figures``, the names of the files that
    ``figures(cfg, results, ctx.out)`` returns), writes ``ctx.out / "results.json"``
    (:func:`write_results`, JSON indent ``indent``) and returns the results. The figures of an
    experiment with a presenter are drawn later by ``hmas reproduce``
    (:func:`hmas.report.experiments.draw_figures`), which fills ``results["figures"]``.
    """
    from hmas.scenarios.config import from_mapping

    def run(ctx: ExperimentContext) -> dict:
        cfg = from_mapping(config_cls, ctx.config, name)
        results = compute(cfg, ctx)
        results["figures"] = [Path(f).name for f in figures(cfg, results, ctx.out)] \
            if figures is not None else []
        return write_results(ctx.out, results, indent)

    return run


def write_results(out: Path, results: Mapping[str, Any], indent: int | None = 2,
                  name: str = "results.json") -> dict:
    """Write ``results`` as JSON to ``out / name`` atomically and return what was written.

    The text goes to a temporary file beside it, which is flushed, fsynced and renamed over
    the old file (:func:`hmas.campaign.store.write_atomic`): a reader never sees a half-written
    file and a crash keeps the previous one.

    Parameters
    ----------
    out : Path
        Folder of the experiment (exists).
    results : Mapping
        The results; converted with :func:`hmas.campaign.store.to_jsonable` (numpy values to
        Python, NaN to null).
    indent : int or None
        JSON indent (None: one line).
    name : str
        File name inside ``out``.

    Returns
    -------
    dict
        The JSON-able results (as stored).
    """
    import json

    from hmas.campaign.store import to_jsonable, write_atomic

    data = to_jsonable(dict(results))
    write_atomic(Path(out) / name, json.dumps(data, indent=indent))
    return data


def unregister(name: str) -> None:
    """Remove an experiment registered outside :data:`EXPERIMENT_MODULES` (tests)."""
    _REGISTRY.pop(name, None)


def known_experiments() -> list[str]:
    """The thesis experiments (chapter order), then any other registered ones."""
    return list(EXPERIMENT_MODULES) + [n for n in _REGISTRY if n not in EXPERIMENT_MODULES]


def _load(name: str) -> None:
    if name in _REGISTRY or name in _IMPORT_ERRORS or name not in EXPERIMENT_MODULES:
        return
    try:
        importlib.import_module(EXPERIMENT_MODULES[name])
    except ModuleNotFoundError as err:
        if err.name == EXPERIMENT_MODULES[name]:
            _IMPORT_ERRORS[name] = "not implemented yet"
        else:
            _IMPORT_ERRORS[name] = f"cannot be imported: {err}"
    except Exception as err:  # noqa: BLE001 - one broken module must not hide the others
        _IMPORT_ERRORS[name] = f"cannot be imported: {type(err).__name__}: {err}"


def available_experiments(names: Sequence[str] | None = None) -> dict[str, str]:
    """Experiment name -> "ok" or the reason it cannot run (not implemented, missing extra).

    ``names`` limits the answer (and the imports) to those experiments: importing all of them
    costs about a second of start-up, a run of one experiment loads only its own modules.
    ``None`` (default) answers for every known experiment. Unknown names are left out.
    """
    known = known_experiments()
    wanted = known if names is None else [n for n in names if n in known]
    out = {}
    for name in wanted:
        _load(name)
        out[name] = "ok" if name in _REGISTRY else _IMPORT_ERRORS.get(name, "not registered")
    return out


def get_experiment(name: str) -> Experiment:
    """The registered experiment ``name``; :class:`InvalidConfigError` if unknown/unavailable."""
    if name not in EXPERIMENT_MODULES and name not in _REGISTRY:
        raise InvalidConfigError(
            f"unknown experiment {name!r}; accepted: {', '.join(known_experiments())}, all"
        )
    _load(name)
    if name not in _REGISTRY:
        raise InvalidConfigError(f"experiment {name!r} {_IMPORT_ERRORS.get(name, 'missing')}")
    return _REGISTRY[name]


def _type_ok(value: Any, default: Any) -> bool:
    if default is None:
        return True
    if isinstance(default, bool):
        return isinstance(value, bool)
    if isinstance(default, float):
        return is_real(value)
    if isinstance(default, int):
        return isinstance(value, int) and not isinstance(value, bool)
    if isinstance(default, (list, tuple)):
        return isinstance(value, (list, tuple))
    if isinstance(default, Mapping):
        return isinstance(value, Mapping)
    return isinstance(value, type(default))


def validate_config(defaults: Mapping[str, Any], user: Mapping[str, Any], where: str) -> dict:
    """Merge ``user`` over ``defaults`` strictly: unknown keys and wrong types raise
    :class:`InvalidConfigError` naming the key (nested tables are checked recursively)."""
    if not isinstance(user, Mapping):
        raise InvalidConfigError(
            f"{where}: expected a table of settings, got {type(user).__name__} ({user!r})")
    out = dict(defaults)
    for key, value in user.items():
        if key not in defaults:
            raise InvalidConfigError(
                f"{where}: unknown key {key!r}; accepted: {', '.join(sorted(defaults))}"
            )
        d = defaults[key]
        if not _type_ok(value, d):
            raise InvalidConfigError(
                f"{where}.{key}: expected {type(d).__name__}, got {type(value).__name__} "
                f"({value!r})"
            )
        if isinstance(d, Mapping) and d:
            value = validate_config(d, value, f"{where}.{key}")
        elif isinstance(d, float):
            value = float(value)
            if not math.isfinite(value):
                raise InvalidConfigError(f"{where}.{key}: expected a finite number, got {value}")
        elif isinstance(d, (list, tuple)) and d and all(is_real(x) for x in d):
            bad = [x for x in value if not is_finite(x)]
            if bad:
                raise InvalidConfigError(
                    f"{where}.{key}: expected a list of finite numbers, got {list(value)!r}")
        out[key] = value
    return out
