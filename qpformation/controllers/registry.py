"""Controllers by name, as experiment files name them.

``closed-form`` is registered here; the QP filter registers ``qp-exact``,
``qp-osqp``, ``qp-cvxpy`` and ``qp-qpsolvers:SOLVER``; the centralised baseline
registers ``qp-central`` (``qp-central:BACKEND``). A name is ``KIND`` or
``KIND:ARGUMENT``; the factory gets the argument (or ``None``) and the parameters.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ..errors import InvalidInputError
from .base import Controller
from .closed_form import ClosedFormSwitching

__all__ = ["controller_names", "make_controller", "register_controller"]

Factory = Callable[[str | None, dict[str, Any]], Controller]
_REGISTRY: dict[str, Factory] = {}
_OPTIONAL = ("qpformation.controllers.qp_filter", "qpformation.controllers.central")


def register_controller(kind: str, factory: Factory) -> None:
    """Register ``factory(argument, params) -> Controller`` under ``kind``."""
    _REGISTRY[kind] = factory


def controller_names() -> list[str]:
    """The registered controller kinds."""
    _load_optional()
    return sorted(_REGISTRY)


def make_controller(name: str, **params: Any) -> Controller:
    """A controller from its experiment name, e.g. ``"closed-form"``, ``"qp-qpsolvers:daqp"``.

    Raises
    ------
    InvalidInputError
        An unknown name or a parameter the controller does not take.
    """
    _load_optional()
    kind, _, arg = name.partition(":")
    if kind not in _REGISTRY:
        raise InvalidInputError(f"unknown controller {name!r}; known: {controller_names()}")
    try:
        ctrl = _REGISTRY[kind](arg or None, dict(params))
    except TypeError as exc:
        raise InvalidInputError(f"controller {name!r}: {exc}") from None
    return ctrl


def _load_optional() -> None:
    """Import the modules that register further controllers."""
    import importlib

    for module in _OPTIONAL:
        try:
            importlib.import_module(module)
        except ImportError:
            pass


def _closed_form(arg: str | None, params: dict[str, Any]) -> Controller:
    if arg:
        raise InvalidInputError(f"controller 'closed-form' takes no ':{arg}' argument")
    return ClosedFormSwitching(**params)


register_controller("closed-form", _closed_form)
