"""The experiment side: experiment files, running them, their tables, figures and report.

The modules import one way, each only from those above it:

- :mod:`.spec`: TOML text to frozen, validated specs; one registry per kind (robot
  models, sensing, faults; controllers through
  :func:`qpformation.controllers.controller_names`), each with "did you mean"; the
  shipped experiment files (``data/``, :func:`shipped_experiments`);
- :mod:`.build`: specs to scenario instances and sweeps (:class:`Experiment`);
- :mod:`.summary`: every metric described, statistics, tables, the one value
  formatter;
- :mod:`.provenance`: versions, platform, git commit, command line;
- :mod:`.figures` and :mod:`.report`: PNG figures and ``report.html``;
- :mod:`.run`: plan, execute (serially, in processes, on Dask), run files, resume,
  the output-folder checks (:func:`compare`, :func:`run_single`).
"""

from __future__ import annotations

from .build import BUILTIN_SCENARIOS, Experiment, load_experiment, parse_experiment
from .comparison import CompareResult, compare, replay_command
from .executors import Interrupted
from .files import SHIPPED_DIR, experiment_path, shipped_experiments
from .folder import FolderState, inspect_folder
from .planning import Run, plan, preflight
from .runfiles import read_runs
from .runs import run_one
from .single import RunOutput, run_folder, run_single
from .spec import (
    FAULTS,
    ROBOT_MODELS,
    SENSING_MODELS,
    ControllerSpec,
    ExperimentSpec,
    instance_seed,
)
from .summary import (
    HEADLINE_METRICS,
    ID_COLUMNS,
    METRICS,
    TIMING_COLUMNS,
    Metric,
    comparison_table,
    format_value,
    headlines,
    summarise,
    summary_markdown,
    worst_runs,
)

__all__ = [
    "BUILTIN_SCENARIOS",
    "FAULTS",
    "HEADLINE_METRICS",
    "ID_COLUMNS",
    "METRICS",
    "ROBOT_MODELS",
    "SENSING_MODELS",
    "SHIPPED_DIR",
    "TIMING_COLUMNS",
    "CompareResult",
    "ControllerSpec",
    "Experiment",
    "ExperimentSpec",
    "FolderState",
    "Interrupted",
    "Metric",
    "Run",
    "RunOutput",
    "compare",
    "comparison_table",
    "experiment_path",
    "format_value",
    "headlines",
    "inspect_folder",
    "instance_seed",
    "load_experiment",
    "parse_experiment",
    "plan",
    "preflight",
    "read_runs",
    "replay_command",
    "run_folder",
    "run_one",
    "run_single",
    "shipped_experiments",
    "summarise",
    "summary_markdown",
    "worst_runs",
]
