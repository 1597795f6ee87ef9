"""The one configuration dialect of the experiments (hmas.scenarios.config)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from hmas.errors import InvalidConfigError
from hmas.scenarios.config import describe, from_mapping, setting, to_dict


@dataclass(frozen=True)
class Toy:
    runs: int = setting(10, minimum=1, doc="Monte Carlo runs")
    sigma_deg: float = setting(0.5, minimum=0.0, doc="bearing noise [deg]")
    gain: float = setting(1.0, minimum=0.0, exclusive_minimum=True)
    prob: float = setting(0.5, minimum=0.0, maximum=1.0, exclusive_maximum=True)
    method: str = setting("iwls", choices=("iwls", "ls"))
    start: list = setting([0.0, 1.0], length=2)
    kinds: list = setting(["uav"], item_choices=("uav", "ugv"))
    limit: float = setting(None, nullable=True)
    plot: bool = setting(True)

    def check(self) -> None:
        if self.runs > 100 and self.plot:
            raise InvalidConfigError("toy: plot needs runs <= 100")


def test_defaults_and_overrides():
    c = from_mapping(Toy, {"runs": 3, "sigma_deg": 1, "kinds": ["ugv", "uav"]}, "toy")
    assert c.runs == 3 and c.sigma_deg == 1.0 and isinstance(c.sigma_deg, float)
    assert c.kinds == ["ugv", "uav"] and c.method == "iwls"
    d = to_dict(c)
    assert d["runs"] == 3 and d["start"] == [0.0, 1.0]
    assert from_mapping(Toy, d, "toy") == c
    assert [k for k, _, _ in describe(Toy)][:2] == ["runs", "sigma_deg"]


def test_defaults_are_not_shared_between_instances():
    a = from_mapping(Toy, {}, "toy")
    a.start.append(5.0)
    assert from_mapping(Toy, {}, "toy").start == [0.0, 1.0]


@pytest.mark.parametrize("user, match", [
    ({"rnus": 3}, r"unknown key 'rnus'; accepted: gain, kinds, limit, method, plot, prob, runs"),
    ({"runs": 2.5}, r"toy.runs: expected an integer, got float"),
    ({"runs": True}, r"toy.runs: expected an integer"),
    ({"runs": 0}, r"toy.runs: must be >= 1 \(Monte Carlo runs\), got 0"),
    ({"gain": 0.0}, r"toy.gain: must be > 0"),
    ({"prob": 1.0}, r"toy.prob: must be < 1.0, got 1.0; accepted: values >= 0.0 and < 1.0"),
    ({"sigma_deg": float("nan")}, r"finite number"),
    ({"sigma_deg": "big"}, r"expected a number, got str"),
    ({"method": "ekf"}, r"'ekf' is not accepted; accepted: 'iwls', 'ls'"),
    ({"start": [1.0]}, r"expected 2 values, got 1"),
    ({"start": [1.0, float("inf")]}, r"list of finite numbers"),
    ({"kinds": ["uav", "boat"]}, r"\['boat'\] not accepted"),
    ({"plot": 1}, r"expected true/false"),
    ({"runs": 200}, r"plot needs runs <= 100"),
])
def test_bad_values_name_the_key_and_what_is_accepted(user, match):
    with pytest.raises(InvalidConfigError, match=match):
        from_mapping(Toy, user, "toy")


def test_not_a_mapping_or_not_a_dataclass():
    with pytest.raises(InvalidConfigError, match="expected a table"):
        from_mapping(Toy, [1, 2], "toy")
    with pytest.raises(InvalidConfigError, match="not a configuration dataclass"):
        from_mapping(dict, {}, "toy")
    assert from_mapping(Toy, {"limit": None}, "toy").limit is None
    assert from_mapping(Toy, {"prob": 0.999}, "toy").prob == 0.999
    assert from_mapping(Toy, {"limit": 2}, "toy").limit == 2


def test_numpy_numbers_are_numbers_and_stored_as_python_ones():
    c = from_mapping(Toy, {"runs": np.int64(3), "sigma_deg": np.float32(0.25),
                           "start": [np.int64(1), np.float64(2.0)], "plot": np.bool_(False)},
                     "toy")
    assert (c.runs, c.sigma_deg, c.start, c.plot) == (3, 0.25, [1, 2.0], False)
    assert [type(x) for x in (c.runs, c.sigma_deg, *c.start, c.plot)] == [int, float, int,
                                                                          float, bool]
    with pytest.raises(InvalidConfigError, match="toy.sigma_deg: expected a number, got bool"):
        from_mapping(Toy, {"sigma_deg": np.bool_(True)}, "toy")
    with pytest.raises(InvalidConfigError, match="toy.runs: must be >= 1"):
        from_mapping(Toy, {"runs": np.int64(0)}, "toy")
    with pytest.raises(InvalidConfigError, match="list of finite numbers"):
        from_mapping(Toy, {"start": [1.0, np.float32("nan")]}, "toy")
