"""Where experiment files are: the shipped ones by name, any other by path, read defensively."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

from .. import limits
from .._validate import did_you_mean, legal_path
from ..errors import ExperimentError, InvalidTypeError, ResourceLimitError

__all__ = ["SHIPPED_DIR", "experiment_path", "read_experiment", "shipped_experiments"]


def _shipped_dir() -> Path:
    """Where the shipped experiment files are: the repository's ``experiments/`` folder.

    The wheel carries that folder as the package data ``qpformation/experiments/``
    (``pyproject.toml`` maps it at build time) and an editable install maps it in place;
    a source checkout imported from its own root (``python -m pytest`` there puts the
    checkout ahead of any installed copy) has it beside the package.
    """
    spec = importlib.util.find_spec("qpformation.experiments")
    if spec is not None and spec.submodule_search_locations:
        return Path(next(iter(spec.submodule_search_locations)))
    checkout = Path(__file__).resolve().parents[2] / "experiments"
    if checkout.is_dir():
        return checkout
    raise ExperimentError(  # pragma: no cover - a broken install
        "the shipped experiment files are not installed "
        "(qpformation.experiments is missing): reinstall qpformation")


#: The folder of the shipped experiment files (``experiments/`` of the repository).
SHIPPED_DIR = _shipped_dir()


def shipped_experiments() -> dict[str, Path]:
    """The experiment files shipped with the package, by name (the file's stem).

    Examples
    --------
    >>> from qpformation.experiment import shipped_experiments
    >>> "paper" in shipped_experiments()
    True
    """
    return {p.stem: p for p in sorted(SHIPPED_DIR.glob("*.toml"))}


def experiment_path(target: str | Path) -> Path:
    """The TOML file that ``target`` names.

    Parameters
    ----------
    target : str or Path
        A path to a TOML file, or the name of a shipped experiment (``"paper"``,
        ``"fig1"``, ...: :func:`shipped_experiments`).

    Raises
    ------
    ExperimentError
        ``target`` is neither a file nor a shipped name; the message lists the
        shipped names, and the nearest one when it looks like a typo.

    Examples
    --------
    >>> from qpformation.experiment import experiment_path
    >>> experiment_path("paper").name
    'paper.toml'
    """
    if not isinstance(target, (str, os.PathLike)):
        raise InvalidTypeError(f"experiment: expected a shipped experiment's name or a TOML "
                               f"file, got {type(target).__name__} {target!r}")
    if str(target) == "":
        raise ExperimentError("experiment: empty name; give a shipped experiment's name "
                              f"({', '.join(shipped_experiments())}) or a TOML file")
    path = legal_path(target, "experiment", ExperimentError)
    if path.exists():
        return path
    shipped = shipped_experiments()
    text = str(target)
    if text in shipped:
        return shipped[text]
    if path.suffix != ".toml" and "/" not in text and os.sep not in text:
        raise ExperimentError(f"unknown experiment {text!r}; {did_you_mean(text, list(shipped))}"
                              f"shipped: {sorted(shipped)} (or give a TOML file)")
    return path


def read_experiment(path: str | Path) -> tuple[str, Path]:
    """The text of the experiment file that ``path`` names, and its path.

    Parameters
    ----------
    path : str or Path
        A TOML file or a shipped experiment's name (:func:`experiment_path`).

    Raises
    ------
    ExperimentError
        The file cannot be read, is not a regular file or is not UTF-8 text.
    ResourceLimitError
        It is larger than :data:`qpformation.limits.MAX_EXPERIMENT_BYTES`.
    """
    path = experiment_path(path)
    if path.exists() and not path.is_dir() and not path.is_file():
        raise ExperimentError(f"{path}: not a TOML file (not a regular file)")
    limit = limits.MAX_EXPERIMENT_BYTES
    try:
        with open(path, "rb") as fh:
            data = fh.read(limit + 1)
    except OSError as exc:
        raise ExperimentError(f"{path}: cannot read the experiment file ({exc.strerror})"
                              ) from None
    if len(data) > limit:
        raise ResourceLimitError(f"{path}: an experiment file of more than "
                                 f"{limits.format_bytes(limit)}, over the limit "
                                 "(qpformation.limits.MAX_EXPERIMENT_BYTES); is it one?")
    try:
        return data.decode("utf-8-sig"), path   # a byte-order mark is dropped
    except UnicodeDecodeError:
        raise ExperimentError(f"{path}: not a TOML file (not UTF-8 text)") from None
