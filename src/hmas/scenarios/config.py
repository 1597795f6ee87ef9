"""One way to declare and check an experiment's configuration: a frozen dataclass.

Each experiment declares its settings as a frozen dataclass whose fields are made with
:func:`setting` (default, accepted range or choices, one-line doc with the unit). Everything
about checking lives here, in one dialect:

* :func:`from_mapping` builds the dataclass from a user mapping (a ``--config`` TOML table):
  unknown keys and wrong types are :class:`~hmas.errors.InvalidConfigError` listing the valid
  keys / the expected type; every value is checked against its range or choices; then the
  class's own ``check(self)`` (cross-key constraints) runs, if it has one; a number is what
  :func:`hmas.campaign.stats.is_real` accepts (bools are not numbers) and numpy scalars are
  stored as the Python ones;
* :func:`to_dict` gives the plain mapping stored in ``results.json`` and used as the registry
  defaults (so ``hmas reproduce`` merges ``--quick`` and user overrides on top of it).

Example
-------
>>> from dataclasses import dataclass
>>> @dataclass(frozen=True)
... class Toy:
...     runs: int = setting(10, minimum=1, doc="Monte Carlo runs")
...     sigma_deg: float = setting(0.5, minimum=0.0, doc="bearing noise [deg]")
...     method: str = setting("iwls", choices=("iwls", "ls"), doc="estimator")
>>> from_mapping(Toy, {"runs": 3}, "toy").runs
3
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any, TypeVar

import numpy as np

from hmas.campaign.stats import is_finite, is_real
from hmas.errors import InvalidConfigError

__all__ = ["setting", "from_mapping", "to_dict", "describe", "MAX_RUNS"]

T = TypeVar("T")

MAX_RUNS = 1_000_000
"""Largest Monte Carlo ``runs`` of an experiment: a million runs are hours to days on a
workstation; more is a typo (an experiment with 10^10 runs asks for tens of GiB before it
starts)."""

_META = "hmas_setting"


def setting(default: Any, *, doc: str = "", minimum: float | None = None,
            maximum: float | None = None, exclusive_minimum: bool = False,
            exclusive_maximum: bool = False, choices: Sequence[Any] | None = None,
            item_choices: Sequence[Any] | None = None, item_type: type | None = None,
            length: int | None = None, min_length: int | None = None,
            nullable: bool = False) -> Any:
    """A dataclass field with its checks.

    Parameters
    ----------
    default
        Default value; lists and dicts are copied for each instance. Its type is the accepted
        type (an int default accepts ints only; a float default accepts ints and floats).
    doc : str
        One line with the unit, shown by :func:`describe` and in error messages.
    minimum, maximum : float, optional
        Inclusive bounds of a number (or of every number of a list); ``exclusive_minimum`` /
        ``exclusive_maximum`` make the lower / upper bound strict.
    choices : sequence, optional
        The accepted values.
    item_choices : sequence, optional
        The accepted values of each item of a list.
    item_type : type, optional
        The accepted type of each item of a list (``int``: integers only, ``float``: integers
        and floats; bools rejected).
    length : int, optional
        Required length of a list.
    min_length : int, optional
        Least length of a list (1: not empty).
    nullable : bool
        ``None`` is accepted too.
    """
    meta = {_META: dict(doc=doc, minimum=minimum, maximum=maximum,
                        exclusive_minimum=exclusive_minimum, exclusive_maximum=exclusive_maximum,
                        choices=None if choices is None else tuple(choices),
                        item_choices=None if item_choices is None else tuple(item_choices),
                        item_type=item_type,
                        length=length, min_length=min_length, nullable=nullable)}
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=lambda d=default: _copy(d), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _copy(v: Any) -> Any:
    if isinstance(v, list):
        return [_copy(x) for x in v]
    if isinstance(v, dict):
        return {k: _copy(x) for k, x in v.items()}
    return v


def _plain(x: Any) -> Any:
    """A numpy scalar as the Python scalar (``np.float32(0.5)`` -> ``0.5``); else ``x``."""
    return x.item() if isinstance(x, np.generic) else x


_TYPE_NAMES = ((bool, "true/false"), (float, "a number"), (int, "an integer"), (str, "a string"),
               ((list, tuple), "a list"), (Mapping, "a table"))  # bool before int


def _type_name(d: Any) -> str:
    return next((name for t, name in _TYPE_NAMES if isinstance(d, t)), type(d).__name__)


def _coerce(where: str, key: str, value: Any, default: Any, meta: dict) -> Any:
    name = f"{where}.{key}"
    value = _plain(value)
    if value is None:
        if meta.get("nullable") or default is None:
            return None
        raise InvalidConfigError(f"{name}: expected {_type_name(default)}, got None")
    if default is None:
        return value
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, float):
        ok = is_real(value)
        if ok:
            value = float(value)
            if not math.isfinite(value):
                raise InvalidConfigError(f"{name}: expected a finite number, got {value}")
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, (list, tuple)):
        ok = isinstance(value, (list, tuple))
        if ok:
            value = [_plain(x) for x in value]
            if default and all(is_real(x) for x in default):
                bad = [x for x in value if not is_finite(x)]
                if bad:
                    raise InvalidConfigError(
                        f"{name}: expected a list of finite numbers, got {value!r}")
    elif isinstance(default, Mapping):
        ok = isinstance(value, Mapping)
        value = dict(value) if ok else value
    else:
        ok = isinstance(value, type(default))
    if not ok:
        raise InvalidConfigError(f"{name}: expected {_type_name(default)}, got "
                                 f"{type(value).__name__} ({value!r})")
    return value


def _check_value(where: str, key: str, value: Any, meta: dict) -> None:
    if value is None:
        return
    name = f"{where}.{key}"
    doc = f" ({meta['doc']})" if meta.get("doc") else ""
    choices = meta.get("choices")
    if choices is not None and value not in choices:
        raise InvalidConfigError(f"{name}: {value!r} is not accepted{doc}; accepted: "
                                 f"{', '.join(map(repr, choices))}")
    items = value if isinstance(value, list) else [value]
    ic = meta.get("item_choices")
    if ic is not None and isinstance(value, list):
        bad = [x for x in value if x not in ic]
        if bad:
            raise InvalidConfigError(f"{name}: {bad!r} not accepted{doc}; each item one of "
                                     f"{', '.join(map(repr, ic))}")
    it = meta.get("item_type")
    if it is not None and isinstance(value, list):
        ok_types = (int, float) if it is float else it
        bad = [x for x in value if isinstance(x, bool) or not isinstance(x, ok_types)]
        if bad:
            raise InvalidConfigError(f"{name}: {bad!r} not accepted{doc}; each item "
                                     f"{_type_name(it())}")
    if meta.get("length") is not None and isinstance(value, list) \
            and len(value) != meta["length"]:
        raise InvalidConfigError(f"{name}: expected {meta['length']} values, got {len(value)}")
    if meta.get("min_length") is not None and isinstance(value, list) \
            and len(value) < meta["min_length"]:
        raise InvalidConfigError(f"{name}: expected at least {meta['min_length']} value(s)"
                                 f"{doc}, got {len(value)}")
    lo, hi = meta.get("minimum"), meta.get("maximum")
    for x in items:
        if not is_real(x):
            continue
        if lo is not None and (x <= lo if meta.get("exclusive_minimum") else x < lo):
            rel = ">" if meta.get("exclusive_minimum") else ">="
            raise InvalidConfigError(f"{name}: must be {rel} {lo}{doc}, got {x!r}; accepted: "
                                     f"{_range_text(lo, hi, meta)}")
        if hi is not None and (x >= hi if meta.get("exclusive_maximum") else x > hi):
            rel = "<" if meta.get("exclusive_maximum") else "<="
            raise InvalidConfigError(f"{name}: must be {rel} {hi}{doc}, got {x!r}; accepted: "
                                     f"{_range_text(lo, hi, meta)}")


def _range_text(lo: float | None, hi: float | None, meta: dict) -> str:
    parts = []
    if lo is not None:
        parts.append(f"{'>' if meta.get('exclusive_minimum') else '>='} {lo}")
    if hi is not None:
        parts.append(f"{'<' if meta.get('exclusive_maximum') else '<='} {hi}")
    return "values " + " and ".join(parts)


def _fields(cls: type) -> list[dataclasses.Field]:
    if not (dataclasses.is_dataclass(cls) and isinstance(cls, type)):
        raise InvalidConfigError(f"{cls!r} is not a configuration dataclass")
    return [f for f in dataclasses.fields(cls) if f.init]


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    return None


def from_mapping(cls: type[T], mapping: Mapping[str, Any] | None, where: str) -> T:
    """Build and check the configuration ``cls`` from ``mapping`` (missing keys: defaults).

    Parameters
    ----------
    cls : dataclass type
        Fields made with :func:`setting`; an optional method ``check(self)`` raises
        :class:`InvalidConfigError` for cross-key constraints.
    mapping : mapping or None
        User values (already merged over nothing else; unknown keys are errors).
    where : str
        Prefix of error messages (the experiment name).

    Raises
    ------
    InvalidConfigError
        Unknown key (listing the accepted ones), wrong type, out-of-range value, bad choice,
        or a failed cross-key check.
    """
    mapping = {} if mapping is None else mapping
    if not isinstance(mapping, Mapping):
        raise InvalidConfigError(f"{where}: expected a table of settings, got "
                                 f"{type(mapping).__name__} ({mapping!r})")
    fields = {f.name: f for f in _fields(cls)}
    unknown = [k for k in mapping if k not in fields]
    if unknown:
        raise InvalidConfigError(f"{where}: unknown key {unknown[0]!r}; accepted: "
                                 f"{', '.join(sorted(fields))}")
    kwargs = {}
    for key, f in fields.items():
        meta = f.metadata.get(_META, {})
        default = _default(f)
        value = _coerce(where, key, mapping[key], default, meta) if key in mapping else default
        _check_value(where, key, value, meta)
        kwargs[key] = value
    cfg = cls(**kwargs)
    check = getattr(cfg, "check", None)
    if callable(check):
        check()
    return cfg


def to_dict(cfg: Any) -> dict:
    """The configuration as a plain dict (lists for tuples), e.g. for ``results.json``."""
    out = {}
    for f in _fields(type(cfg)):
        v = getattr(cfg, f.name)
        out[f.name] = _copy(list(v) if isinstance(v, tuple) else v)
    return out


def describe(cls: type) -> list[tuple[str, Any, str]]:
    """``(key, default, doc)`` of every setting, for documentation and ``--help`` text."""
    return [(f.name, _default(f), f.metadata.get(_META, {}).get("doc", ""))
            for f in _fields(cls)]

