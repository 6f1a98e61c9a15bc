"""The experiment side: experiment files, running them, their tables, figures and report.

The file format is documented in ``docs/experiments.md``. The modules:

- :mod:`.checker` and :mod:`.spec`: TOML text to frozen, validated specs; one registry
  per kind (robot models, sensing, faults; controllers through
  :func:`qpformation.controllers.controller_names`), each with "did you mean";
- :mod:`.files`: the shipped experiment files (the repository's ``experiments/``,
  :func:`shipped_experiments`) and reading a file defensively;
- :mod:`.build` and :mod:`.draws`: specs to scenario instances and sweeps
  (:class:`Experiment`), and a sweep's draws;
- :mod:`.planning`, :mod:`.runs`, :mod:`.runfiles`: the run plan and the preflight,
  running runs and chunks, the run files;
- :mod:`.lock`, :mod:`.folder`, :mod:`.executors`, :mod:`.dask_`: the output folder and
  its lock, serial, process and Dask execution;
- :mod:`.comparison` (:func:`compare`) and :mod:`.single` (:func:`run_single`);
- :mod:`.summary`, :mod:`.tables`, :mod:`.figures`, :mod:`.report`,
  :mod:`.provenance`: every metric described, the tables of a compare folder, PNG
  figures, ``report.html``, versions and the command line.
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
