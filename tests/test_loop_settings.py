"""hmas.sim.systems.active_sensing.check_loop_settings: the checks of a sampled loop's settings."""

from __future__ import annotations

import pytest

from hmas.errors import InvalidConfigError
from hmas.sim.systems.active_sensing import ActiveSensingParams, check_loop_settings


@pytest.mark.parametrize("field,value", [("gain", 0.0), ("gain", True), ("period", -0.1),
                                         ("eps", float("nan")), ("duration", float("inf"))])
def test_positive_fields_are_checked(field, value):
    with pytest.raises(InvalidConfigError, match=field):
        ActiveSensingParams(**{field: value})


def test_duration_shorter_than_one_period_is_an_error():
    with pytest.raises(InvalidConfigError, match="shorter than one period"):
        ActiveSensingParams(period=0.5, duration=0.2)


def test_only_the_named_fields_are_checked():
    class Loop:
        gain, period, duration, other = 1.0, 0.1, 1.0, -5.0
        steps = 10

    check_loop_settings(Loop(), ("gain", "period", "duration"))
    with pytest.raises(InvalidConfigError, match="other"):
        check_loop_settings(Loop(), ("gain", "other"))
