"""Input checks shared by the model classes (private)."""

from __future__ import annotations

import difflib
import functools
import inspect
import math
import os
import stat
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from . import limits
from .errors import (
    InvalidInputError,
    InvalidTypeError,
    QPFormationError,
    UserFunctionError,
    UserFunctionTypeError,
)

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
         allow_inf: bool = False, length: bool = False) -> float:
    """Return ``value`` as a float after checking it is a finite (or allowed inf) number.

    ``length=True`` (a coordinate or radius [m], squared by the constraints) also
    bounds it by ±:data:`qpformation.limits.MAX_MAGNITUDE`: a radius of 1e200 would
    overflow in its square. An integer too large for a float is refused either way.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidTypeError(f"{field} must be a number, got {value!r}")
    try:
        x = float(value)
    except OverflowError:            # an integer of hundreds of digits
        raise InvalidInputError(f"{field} must be a number a float can hold, got an integer "
                                f"of {len(str(abs(int(value))))} digits") from None
    if math.isnan(x):
        raise InvalidInputError(f"{field} must be a number, got NaN")
    if math.isinf(x) and not (allow_inf and x > 0):
        raise InvalidInputError(f"{field} must be finite, got {x}")
    if length and abs(x) > limits.MAX_MAGNITUDE and not math.isinf(x):
        raise InvalidInputError(f"{field} must be within ±{limits.MAX_MAGNITUDE:g} (its square "
                                f"must stay finite; qpformation.limits.MAX_MAGNITUDE), got {x}")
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
    x = real(value[0], f"{field}[0]", length=True)
    y = real(value[1], f"{field}[1]", length=True)
    return (x, y)


def plain_point(value: Any) -> tuple[float, float] | None:
    """``value`` if it is a tuple of two finite floats within ±MAX_MAGNITUDE (fast), else None."""
    if type(value) is tuple and len(value) == 2:
        x, y = value
        big = limits.MAX_MAGNITUDE
        if type(x) is float and type(y) is float and -big <= x <= big and -big <= y <= big:
            return value                     # (NaN fails the comparisons)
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


#: The longest file name and path the checks accept (bytes; Linux's NAME_MAX, PATH_MAX).
NAME_MAX = 255
PATH_MAX = 4096


def legal_path(value: Any, field: str, error: type[Exception] = InvalidInputError) -> Path:
    """``value`` as a :class:`~pathlib.Path` if it can name a file here, else raise.

    A path is a non-empty ``str`` or ``os.PathLike`` without NUL characters, at most
    :data:`PATH_MAX` bytes long, and none of its parts longer than :data:`NAME_MAX`
    bytes (what the system would refuse with ``ENAMETOOLONG``). ``error`` is the
    class raised for a bad value (a wrong type is an :class:`InvalidTypeError`).
    """
    if not isinstance(value, (str, os.PathLike)):
        raise InvalidTypeError(f"{field} must be a path, got {type(value).__name__} {value!r}")
    try:
        text = os.fsdecode(value)
    except (TypeError, ValueError):
        raise InvalidTypeError(f"{field} must be a path, got {value!r}") from None
    if not text:
        raise error(f"{field}: an empty path")
    if "\0" in text:
        raise error(f"{field}: a path cannot hold a NUL character, got {_short(text)}")
    size = len(os.fsencode(text))
    if size > PATH_MAX:
        raise error(f"{field}: a path of {size} bytes, longer than the system allows "
                    f"({PATH_MAX}): {_short(text)}")
    for part in Path(text).parts:
        if len(os.fsencode(part)) > NAME_MAX:
            raise error(f"{field}: a file name of {len(os.fsencode(part))} bytes, longer "
                        f"than the system allows ({NAME_MAX}): {_short(part)}")
    return Path(text)


def regular_file(value: Any, field: str, error: type[Exception] = InvalidInputError) -> Path:
    """``value`` as a Path if it names an existing regular file (:func:`legal_path` first).

    A folder, a named pipe, a device (``/dev/zero``), a socket or a missing file is
    refused, naming ``field`` and what it is: reading one would hang or never end.
    """
    path = legal_path(value, field, error)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise error(f"{field}: no such file: {_short(str(path))}") from None
    except OSError as exc:
        raise error(f"{field}: cannot read {_short(str(path))} ({exc.strerror})") from None
    if not stat.S_ISREG(mode):
        kind = ("a folder" if stat.S_ISDIR(mode) else "a named pipe" if stat.S_ISFIFO(mode)
                else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
                else "a socket" if stat.S_ISSOCK(mode) else "not a regular file")
        raise error(f"{field}: {_short(str(path))} is {kind}, not a regular file")
    return path


def _shown(value: Any, most: int = 80) -> str:
    """``repr(value)`` on one line, cut to ``most`` characters."""
    text = " ".join(repr(value).split())
    return text if len(text) <= most else text[:most - 3] + "..."


def _short(text: str, most: int = 80) -> str:
    """``text`` quoted, cut to ``most`` characters."""
    return repr(text if len(text) <= most else text[:most - 3] + "...")


def real_array(value: Any, who: str, shape: tuple[int, ...], *,
               rows: Sequence[str] | None = None, verb: str = "returned", finite: bool = True,
               error: Callable[[str], Exception] = InvalidInputError,
               type_error: Callable[[str], Exception] = InvalidTypeError) -> NDArray[np.float64]:
    """``value`` as a float64 array of ``shape`` holding real, finite numbers, else raise.

    The one check of every array a user hands in or a user's function hands back
    (commands, rewards, constraint values): integers and floats are taken; booleans,
    complex numbers, strings (numeric or not), ``None``, objects and ragged sequences
    are a ``type_error``; a shape other than ``shape`` (up to axes of length 1) or a
    NaN or infinity is an ``error``, naming the row (``rows[i]``, a robot) at fault.

    Parameters
    ----------
    value
        What was given or returned.
    who : str
        Who gave it, opening the message (``"QPSafetyFilter.nominal"``).
    shape : tuple of int
        The documented shape (``()`` for one number).
    rows : sequence of str, optional
        The names of the first axis's rows.
    verb : str
        ``"returned"`` (a function's result) or ``"got"`` (an argument).
    finite : bool
        Refuse NaN and infinities here (False: the caller names them, with the time).
    error, type_error : callable
        Make the exception raised from its message.
    """
    what = "one number" if shape == () else f"numbers of shape {shape}"

    def wrong(got: str) -> str:
        return (f"{who} returned {got}; it must return {what}" if verb == "returned"
                else f"{who} must be {what}, got {got}")

    if isinstance(value, (str, bytes)):
        raise type_error(wrong(f"{_shown(value)} (a string)"))
    try:
        raw = np.asarray(value)
    except Exception:                # a ragged sequence, or an object numpy refuses
        raw = np.asarray(None)
    if raw.dtype.kind not in "iuf":
        kind = {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "strings"}.get(
            raw.dtype.kind, "not numbers")
        raise type_error(wrong(f"{_shown(value)} ({kind})"))
    arr = raw.astype(np.float64)
    if arr.shape != shape:
        if arr.size != math.prod(shape) or np.squeeze(arr).shape != tuple(
                d for d in shape if d != 1):
            raise error(f"{who} must return {'one number' if shape == () else f'shape {shape}'}"
                        f", got shape {arr.shape}" if verb == "returned" else
                        f"{who} must have shape {shape}, got {arr.shape}")
        arr = arr.reshape(shape)
    if not finite:
        return arr
    ok = np.isfinite(arr)
    if not ok.all():
        if rows is not None and arr.ndim:
            i = int(np.flatnonzero(~ok.reshape(len(arr), -1).all(axis=1))[0])
            raise error(f"{who} {verb} values that are not finite: robot {rows[i]!r} is not "
                        f"finite: {arr[i].tolist()}")
        raise error(f"{who} {verb} {_shown(arr.tolist())}, which is not finite")
    return arr


def user_call(fn: Callable[..., Any], who: str, args: Sequence[Any], shape: tuple[int, ...], *,
              rows: Sequence[str] | None = None,
              error: Callable[[str], Exception] = UserFunctionError,
              type_error: Callable[[str], Exception] = UserFunctionTypeError
              ) -> NDArray[np.float64]:
    """``fn(*args)`` of a user's function, checked by :func:`real_array`; the one wrapper.

    Every function a user hands the library (a constraint's ``g`` and gradients, a
    filter's ``nominal``, an environment's ``reward``) is called through this: whatever
    it raises (but a ``KeyboardInterrupt``) becomes ``error`` (a
    :class:`~qpformation.errors.UserFunctionError`) naming ``who``, with the user's
    exception chained as ``__cause__``; whatever it returns must be real, finite numbers
    of ``shape`` (else a :class:`~qpformation.errors.UserFunctionTypeError` for what is
    not numbers).
    """
    try:
        value = fn(*args)
    except Exception as exc:
        raise error(f"{who} raised {type(exc).__name__}: {exc}") from exc
    return real_array(value, who, shape, rows=rows, error=error, type_error=type_error)


def check_nesting(value: Any, field: str, error: Callable[[str], Exception] = InvalidInputError
                  ) -> None:
    """Refuse lists and tables (dicts) nested deeper than ``limits.MAX_NESTING``.

    Walked without recursion, so that no depth makes it fail on its own; a value that
    passes can be walked recursively (copied, compared, written as JSON) safely.
    """
    most = limits.MAX_NESTING
    stack: list[tuple[Any, int]] = [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict):
            children: Any = item.values()
        elif isinstance(item, (list, tuple)):
            children = item
        else:
            continue
        if depth >= most:
            raise error(f"{field}: lists and tables nested more than {most} deep "
                        "(qpformation.limits.MAX_NESTING)")
        stack.extend((c, depth + 1) for c in children)
