"""Input checks shared by the model classes (private)."""

from __future__ import annotations

import difflib
import functools
import inspect
import math
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import numpy as np

from .errors import InvalidInputError, InvalidTypeError, QPFormationError

__all__: list[str] = []

_C = TypeVar("_C", bound=Callable[..., Any])


def name(value: Any, field: str) -> str:
    """Return ``value`` if it is a non-empty robot name, else raise naming ``field``."""
    if not isinstance(value, str):
        raise InvalidTypeError(f"{field} must be a robot name (str), got {value!r}")
    if not value:
        raise InvalidInputError(f"{field} must be a non-empty robot name")
    return value


def real(value: Any, field: str, *, positive: bool = False, nonnegative: bool = False,
         allow_inf: bool = False) -> float:
    """Return ``value`` as a float after checking it is a finite (or allowed inf) number."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidTypeError(f"{field} must be a number, got {value!r}")
    x = float(value)
    if math.isnan(x):
        raise InvalidInputError(f"{field} must be a number, got NaN")
    if math.isinf(x) and not (allow_inf and x > 0):
        raise InvalidInputError(f"{field} must be finite, got {x}")
    if positive and not x > 0:
        raise InvalidInputError(f"{field} must be > 0, got {x}")
    if nonnegative and not x >= 0:
        raise InvalidInputError(f"{field} must be >= 0, got {x}")
    return x


def point(value: Any, field: str) -> tuple[float, float]:
    """Return a finite planar point ``(x, y)`` [m], else raise naming ``field``."""
    plain = plain_point(value)
    if plain is not None:
        return plain
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise InvalidTypeError(f"{field} must be a point (x, y), got {value!r}")
    if len(value) != 2:
        raise InvalidInputError(f"{field} must be a point (x, y) of 2 numbers, got {value!r}")
    x = real(value[0], f"{field}[0]")
    y = real(value[1], f"{field}[1]")
    return (x, y)


def plain_point(value: Any) -> tuple[float, float] | None:
    """``value`` if it is a tuple of two finite floats (the common case, fast), else None."""
    if type(value) is tuple and len(value) == 2:
        x, y = value
        if type(x) is float and type(y) is float and math.isfinite(x) and math.isfinite(y):
            return value
    return None


def flag(value: Any, field: str) -> bool:
    """Return ``value`` if it is a bool (or a numpy bool), else raise naming ``field``."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise InvalidTypeError(f"{field} must be True or False, got {value!r}")


def did_you_mean(name: str, known: Sequence[str]) -> str:
    """``"did you mean 'x'? "`` for the known name nearest to ``name``, or ``""``."""
    near = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return f"did you mean {near[0]!r}? " if near else ""


def arguments_problem(who: str, func: Callable[..., Any], args: Sequence[Any],
                      kwargs: dict[str, Any], bound: bool = False) -> str | None:
    """What is wrong with calling ``func(*args, **kwargs)``, or None if the call binds.

    Parameters
    ----------
    who : str
        The name shown (``"Stop()"``).
    func : callable
        The function (a class's ``__init__`` with ``bound=True``: its first
        parameter, ``self``, is not counted).
    args, kwargs
        The call's arguments.
    """
    sig = inspect.signature(func)
    params = list(sig.parameters.values())[1 if bound else 0:]
    sig = sig.replace(parameters=params)
    try:
        sig.bind(*args, **kwargs)
        return None
    except TypeError as exc:
        reason = str(exc)
    kinds = inspect.Parameter
    positional = [p.name for p in params if p.kind in (kinds.POSITIONAL_ONLY,
                                                       kinds.POSITIONAL_OR_KEYWORD)]
    keywords = [p.name for p in params if p.kind in (kinds.POSITIONAL_OR_KEYWORD,
                                                     kinds.KEYWORD_ONLY)]
    takes = ", ".join(p.name for p in params
                      if p.kind not in (kinds.VAR_POSITIONAL, kinds.VAR_KEYWORD))
    if len(args) > len(positional) and not any(p.kind is kinds.VAR_POSITIONAL for p in params):
        most = len(positional)
        if not most:
            return (f"{who} takes no positional arguments, got {len(args)}; "
                    + (f"give them by keyword (it takes {takes})" if takes
                       else "it takes no arguments"))
        shown = ", ".join(positional)
        return (f"{who} takes at most {most} positional argument{'' if most == 1 else 's'} "
                f"({shown}), got {len(args)}; give the others by keyword"
                + (f" (it takes {takes})" if takes != shown else ""))
    if not any(p.kind is kinds.VAR_KEYWORD for p in params):
        for k in kwargs:
            if k not in keywords:
                return (f"{who} takes no argument {k!r}; {did_you_mean(k, keywords)}"
                        f"it takes {takes or 'no arguments'}")
    for i, k in enumerate(positional[:len(args)]):
        if k in kwargs:
            return f"{who} got {k!r} twice: as positional argument {i + 1} and by keyword"
    given = set(positional[:len(args)]) | set(kwargs)
    missing = [p.name for p in params if p.default is kinds.empty and p.name not in given
               and p.kind not in (kinds.VAR_POSITIONAL, kinds.VAR_KEYWORD)]
    if missing:
        return (f"{who} is missing the argument{'s' if len(missing) > 1 else ''} "
                f"{', '.join(repr(m) for m in missing)}; it takes {takes}")
    return f"{who}: {reason}"  # pragma: no cover - every binding failure is named above


def checked_arguments(obj: _C) -> _C:
    """Make a call with arguments ``obj`` does not take an :class:`InvalidTypeError`.

    ``obj`` is a class (its ``__init__`` is wrapped, for it and the subclasses that
    do not define their own), a function or a method (first parameter ``self`` or
    ``cls``; under ``classmethod``, the decorator goes below it). The wrapped call
    runs as before; only when it raises a ``TypeError`` that is not the library's own
    are its arguments bound against the signature, and a call that does not bind (too
    many positional arguments, an unknown keyword, a missing or doubled argument) is
    reported naming the class or function, the count and the parameters it takes.
    """
    if isinstance(obj, type):
        init: Callable[..., None] = obj.__init__  # type: ignore[misc]

        @functools.wraps(init)
        def __init__(self: Any, *args: Any, **kwargs: Any) -> None:
            try:
                init(self, *args, **kwargs)
            except QPFormationError:
                raise
            except TypeError:
                problem = arguments_problem(f"{type(self).__name__}()", init, args, kwargs,
                                            bound=True)
                if problem is None:
                    raise
                raise InvalidTypeError(problem) from None

        obj.__init__ = __init__  # type: ignore[misc]
        return obj
    func = obj
    method = next(iter(inspect.signature(func).parameters), None) in ("self", "cls")
    who = f"{func.__qualname__ if method else func.__name__}()"

    @functools.wraps(func)
    def call(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except QPFormationError:
            raise
        except TypeError:
            problem = arguments_problem(who, func, args[1:] if method else args, kwargs,
                                        bound=method)
            if problem is None:
                raise
            raise InvalidTypeError(problem) from None

    return call  # type: ignore[return-value]
