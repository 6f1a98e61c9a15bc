"""Controllers by name, as experiment files name them: one plain dict, :data:`CONTROLLERS`.

A name is ``KIND`` or ``KIND:ARGUMENT``; the kind's factory gets the argument (or
``None``) and the parameters: ``closed-form``; ``qp-exact``, ``qp-osqp``,
``qp-cvxpy`` (``qp-cvxpy:SOLVER``) and ``qp-qpsolvers:SOLVER`` (the QP filter with
that backend); ``qp-central`` (``qp-central:BACKEND``, the team QP); ``orca`` (ORCA
through ``pyrvo``, the extra ``qpformation[orca]``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ..errors import InvalidInputError
from .base import Controller
from .central import CentralisedQP
from .closed_form import ClosedFormSwitching
from .orca_ import OrcaController
from .qp_filter import QPSafetyFilter

__all__ = ["CONTROLLERS", "controller_names", "make_controller", "register_controller"]

Factory = Callable[[str | None, dict[str, Any]], Controller]


def _closed_form(arg: str | None, params: dict[str, Any]) -> Controller:
    if arg:
        raise InvalidInputError(f"controller 'closed-form' takes no ':{arg}' argument")
    return ClosedFormSwitching(**params)


def _filter(kind: str, needs_solver: bool) -> Factory:
    """The factory of ``qp-KIND``: the QP filter with backend ``KIND``."""
    def make(arg: str | None, params: dict[str, Any]) -> Controller:
        if arg and not needs_solver and kind != "cvxpy":
            raise InvalidInputError(f"controller 'qp-{kind}' takes no ':{arg}' argument")
        if needs_solver and not arg and "solver" not in params:
            raise InvalidInputError(f"controller 'qp-{kind}' needs a solver: "
                                    f"'qp-{kind}:SOLVER', e.g. 'qp-qpsolvers:daqp'")
        if arg:
            params = {**params, "solver": arg}
        params.setdefault("name", f"qp-{kind}" + (f":{params['solver']}"
                                                  if params.get("solver") else ""))
        return QPSafetyFilter(backend=kind, **params)
    return make


def _central(arg: str | None, params: dict[str, Any]) -> Controller:
    if arg:
        params = {**params, "backend": arg}
    return CentralisedQP(**params)


def _orca(arg: str | None, params: dict[str, Any]) -> Controller:
    if arg:
        raise InvalidInputError(f"controller 'orca' takes no ':{arg}' argument")
    return OrcaController(**params)


#: Every controller kind an experiment file can name, and its factory
#: ``factory(argument, params) -> Controller``.
CONTROLLERS: dict[str, Factory] = {
    "closed-form": _closed_form,
    "qp-exact": _filter("exact", False),
    "qp-osqp": _filter("osqp", False),
    "qp-cvxpy": _filter("cvxpy", False),
    "qp-qpsolvers": _filter("qpsolvers", True),
    "qp-central": _central,
    "orca": _orca,
}


def register_controller(kind: str, factory: Factory) -> None:
    """Add ``factory(argument, params) -> Controller`` under ``kind`` (a controller of your own).

    Examples
    --------
    >>> import qpformation as qf
    >>> from qpformation.controllers import make_controller, register_controller
    >>> register_controller("slow-closed-form",
    ...                     lambda argument, params: qf.ClosedFormSwitching(gain=0.5, **params))
    >>> make_controller("slow-closed-form").gain
    0.5
    """
    if not isinstance(kind, str) or not kind or ":" in kind:
        raise InvalidInputError(f"register_controller: kind must be a name without ':', "
                                f"got {kind!r}")
    if not callable(factory):
        raise InvalidInputError(f"register_controller: factory must be callable, "
                                f"got {factory!r}")
    CONTROLLERS[kind] = factory


def controller_names() -> list[str]:
    """The controller kinds, sorted.

    Examples
    --------
    >>> from qpformation.controllers import controller_names
    >>> names = controller_names()       # the built-in ones, and any a program registered
    >>> {"closed-form", "orca", "qp-central", "qp-cvxpy", "qp-exact", "qp-osqp",
    ...  "qp-qpsolvers"} <= set(names)
    True
    >>> names == sorted(names)
    True
    """
    return sorted(CONTROLLERS)


def make_controller(name: str, **params: Any) -> Controller:
    """A controller from its experiment name, e.g. ``"closed-form"``, ``"qp-qpsolvers:daqp"``.

    Raises
    ------
    InvalidInputError
        An unknown name or a parameter the controller does not take.

    Examples
    --------
    >>> from qpformation.controllers import make_controller
    >>> make_controller("qp-osqp", safety="sampled").name
    'qp-osqp'
    """
    kind, _, arg = str(name).partition(":")
    if kind not in CONTROLLERS:
        raise InvalidInputError(f"unknown controller {name!r}; known: {controller_names()}")
    try:
        return CONTROLLERS[kind](arg or None, dict(params))
    except TypeError as exc:
        raise InvalidInputError(f"controller {name!r}: {exc}") from None
