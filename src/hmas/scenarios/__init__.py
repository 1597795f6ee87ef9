"""One module per thesis experiment, registered by name (see :mod:`hmas.scenarios.registry`)."""

from hmas.scenarios.registry import (
    EXPERIMENT_MODULES,
    Experiment,
    ExperimentContext,
    available_experiments,
    config_run,
    get_experiment,
    known_experiments,
    register,
    register_config,
    unregister,
    validate_config,
    write_results,
)

__all__ = [
    "EXPERIMENT_MODULES",
    "Experiment",
    "ExperimentContext",
    "available_experiments",
    "config_run",
    "get_experiment",
    "known_experiments",
    "register",
    "register_config",
    "unregister",
    "validate_config",
    "write_results",
]
