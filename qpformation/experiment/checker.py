"""The experiment file's checker: every key checked, every error naming the file and key."""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import Any

from .._validate import did_you_mean, real
from ..errors import ExperimentError, InvalidInputError

__all__ = ["lookup"]


def norm(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower())


def lookup(registry: Mapping[str, Any], name: str, what: str) -> Any:
    """The entry of ``registry`` that ``name`` names.

    ``name`` is a key, or a key or the entry's class name spelled with another case
    or ``-``/``_``.

    Parameters
    ----------
    registry : mapping
        One of :data:`ROBOT_MODELS`, :data:`SENSING_MODELS`, :data:`FAULTS`.
    name : str
        The name in the experiment file.
    what : str
        What the registry holds, for the message (``"robot model"``).

    Raises
    ------
    ExperimentError
        ``name`` names nothing; the message gives the nearest name and every name.
    """
    if name in registry:
        return registry[name]
    want = norm(name)
    for key, entry in registry.items():
        if want in (norm(key), norm(getattr(entry, "__name__", key))):
            return entry
    raise ExperimentError(f"unknown {what} {name!r}; {did_you_mean(name, list(registry))}"
                          f"known: {sorted(registry)}")

TOP_KEYS = {"experiment", "scenario", "controllers", "sweep"}
EXPERIMENT_KEYS = {"name", "seed", "description"}
COMMON_SCENARIO_KEYS = {"name", "duration", "dt", "robot", "robots", "faults", "sensing",
                        "headings",
                         "world", "collisions"}
FULL_SCENARIO_KEYS = COMMON_SCENARIO_KEYS | {"formation", "initial", "constraints"}
SWEEP_KEYS = {"instances", "robots", "perturb", "faults", "world", "models", "models_per",
              "headings"}
SWEEP_WORLD_KEYS = {"obstacles", "radius", "border", "gap", "clearance", "keep_out", "kappa",
                     "attempts"}
SWEEP_FAULT_KEYS = {"type", "count", "robots", "start", "duration", "factor"}


class Checker:
    """Raises :class:`ExperimentError` naming the file and the key."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, key: str, message: str) -> ExperimentError:
        """An :class:`ExperimentError` that names the file and ``key``."""
        where = f"{self.source}: {key}: " if key else f"{self.source}: "
        return ExperimentError(where + message)

    def table(self, value: Any, key: str) -> dict[str, Any]:
        """``value`` as a table."""
        if not isinstance(value, Mapping):
            raise self.fail(key, f"expected a table, got {show(value)}")
        return dict(value)

    def keys(self, table: Mapping[str, Any], allowed: set[str], key: str) -> None:
        """Refuse a key of ``table`` that is not in ``allowed`` (with the nearest one)."""
        for k in table:
            if k not in allowed:
                raise self.fail(join_key(key, k), f"unknown key; {did_you_mean(k, sorted(allowed))}"
                                               f"expected one of {sorted(allowed)}")

    def required(self, table: Mapping[str, Any], k: str, key: str) -> Any:
        """``table[k]``, or a "missing key" error."""
        if k not in table:
            raise self.fail(join_key(key, k), "missing key")
        return table[k]

    def number(self, value: Any, key: str, *, positive: bool = False,
               nonnegative: bool = False, allow_inf: bool = False) -> float:
        """``value`` as a float (``"inf"`` allowed with ``allow_inf``)."""
        if allow_inf and isinstance(value, str) and value.lower() in ("inf", "infinity"):
            return math.inf
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, f"expected a number, got {show(value)}")
        try:                        # the one check of numbers (_validate.real), here named
            x = real(value, key, allow_inf=allow_inf)
        except InvalidInputError as exc:
            raise self.fail(key, str(exc).removeprefix(f"{key} ")) from None
        if positive and not x > 0:
            raise self.fail(key, f"must be > 0, got {value}")
        if nonnegative and not x >= 0:
            raise self.fail(key, f"must be >= 0, got {value}")
        return x

    def integer(self, value: Any, key: str, *, minimum: int | None = None) -> int:
        """``value`` as an int (not a bool)."""
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"expected an integer, got {show(value)}")
        if minimum is not None and value < minimum:
            raise self.fail(key, f"must be >= {minimum}, got {value}")
        return value

    def string(self, value: Any, key: str) -> str:
        """``value`` as a non-empty str."""
        if not isinstance(value, str) or not value:
            raise self.fail(key, f"expected a non-empty string, got {show(value)}")
        return value

    def point(self, value: Any, key: str) -> tuple[float, float]:
        """``value`` as a point ``[x, y]``."""
        if not isinstance(value, list) or len(value) != 2:
            raise self.fail(key, f"expected a point [x, y], got {show(value)}")
        return (self.number(value[0], f"{key}[0]"), self.number(value[1], f"{key}[1]"))

    def interval(self, value: Any, key: str, *, positive: bool = False,
                 nonnegative: bool = False, allow_inf: bool = False) -> tuple[float, float]:
        """A number ``x`` (the interval ``[x, x]``) or ``[lo, hi]``."""
        if isinstance(value, list):
            if len(value) != 2:
                raise self.fail(key, f"expected a number or [low, high], got {show(value)}")
            lo = self.number(value[0], f"{key}[0]", positive=positive,
                             nonnegative=nonnegative, allow_inf=allow_inf)
            hi = self.number(value[1], f"{key}[1]", positive=positive,
                             nonnegative=nonnegative, allow_inf=allow_inf)
            if hi < lo:
                raise self.fail(key, f"expected low <= high, got {value}")
            return (lo, hi)
        x = self.number(value, key, positive=positive, nonnegative=nonnegative,
                        allow_inf=allow_inf)
        return (x, x)

    def int_interval(self, value: Any, key: str, minimum: int) -> tuple[int, int]:
        """An integer ``n`` (``[n, n]``) or ``[lo, hi]``."""
        if isinstance(value, list):
            if len(value) != 2:
                raise self.fail(key, f"expected an integer or [low, high], got {show(value)}")
            lo = self.integer(value[0], f"{key}[0]", minimum=minimum)
            hi = self.integer(value[1], f"{key}[1]", minimum=minimum)
            if hi < lo:
                raise self.fail(key, f"expected low <= high, got {value}")
            return (lo, hi)
        x = self.integer(value, key, minimum=minimum)
        return (x, x)


def show(value: Any) -> str:
    kind = {bool: "boolean", int: "integer", float: "number", str: "string", list: "array",
            dict: "table"}.get(type(value), type(value).__name__)
    return f"{kind} {value!r}"


def join_key(key: str, k: str | int) -> str:
    if isinstance(k, int):
        return f"{key}[{k}]"
    return f"{key}.{k}" if key else k


def lookup_at(ck: Checker, registry: Mapping[str, Any], value: Any, key: str, what: str
              ) -> Any:
    """:func:`lookup` of the name at ``key``, its error naming the file and the key."""
    name = ck.string(value, key)
    try:
        return lookup(registry, name, what)
    except ExperimentError as exc:
        raise ck.fail(key, str(exc)) from None
