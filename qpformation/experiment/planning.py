"""Planning a comparison: its runs, their chunks, and the instances built before the first run."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ExperimentError, QPFormationError
from .build import Experiment
from .figures import safe_name

__all__ = [
    "DEFAULT_BATCH", "JOBS_PER_CORE", "PREFLIGHT_SAMPLE", "Run", "chunks", "plan", "preflight",
    "preflight_instances",
]


@dataclass(frozen=True)
class Run:
    """One planned run: a scenario instance and a controller.

    Attributes
    ----------
    instance : int
        Scenario instance index.
    controller : str
        Controller label.
    index : int
        Position of the controller in the experiment (file names, ordering).

    Examples
    --------
    >>> from qpformation.experiment import Run
    >>> Run(instance=0, controller="closed-form", index=0).instance
    0
    """

    instance: int
    controller: str
    index: int

    @property
    def run_id(self) -> str:
        """File stem of the run in ``DIR/runs``."""
        return f"{self.instance:05d}-{self.index:02d}-{safe_name(self.controller)}"


def plan(experiment: Experiment) -> list[Run]:
    """Every run of ``experiment``, instance-major, controllers in file order.

    A controller with ``instances = N``
    (:attr:`~qpformation.experiment.spec.ControllerSpec.instances`) has runs on
    instances ``0 .. N - 1`` only.

    Examples
    --------
    >>> from qpformation.experiment import load_experiment, plan
    >>> runs = plan(load_experiment("paper"))
    >>> runs[0]
    Run(instance=0, controller='closed-form', index=0)
    """
    return [Run(k, c.label, j) for k in range(experiment.instances)
            for j, c in enumerate(experiment.controllers) if k < c.instances]


def chunks(todo: Sequence[Run], batch_size: int | None, jobs: int) -> list[list[Run]]:
    """The runs grouped into work units: chunks of one controller's instances.

    ``batch_size`` instances per chunk (``None``: enough chunks to keep ``jobs``
    workers busy, at most :data:`DEFAULT_BATCH` instances each; ``1``: every run alone).
    """
    by_controller: dict[str, list[Run]] = {}
    for r in todo:
        by_controller.setdefault(r.controller, []).append(r)
    out: list[list[Run]] = []
    for runs in by_controller.values():
        size = batch_size
        if size is None:
            size = max(1, min(DEFAULT_BATCH, -(-len(runs) // (4 * max(jobs, 1)))))
        out += [runs[i:i + size] for i in range(0, len(runs), size)]
    return out


#: Most instances in one chunk when ``compare`` chooses the batch size.
DEFAULT_BATCH = 250

#: Most local worker processes per core ``compare`` starts (``jobs``).
JOBS_PER_CORE = 4


#: Scenario instances :func:`preflight` builds: every instance of a sweep of at most
#: this many; of a larger one, the first half of this many and as many more drawn at
#: random from the rest (from the experiment's seed: the same ones every time).
PREFLIGHT_SAMPLE = 64


def preflight_instances(experiment: Experiment) -> list[int]:
    """The scenario instances :func:`preflight` builds (:data:`PREFLIGHT_SAMPLE`), in order."""
    n = experiment.instances
    if n <= PREFLIGHT_SAMPLE:
        return list(range(n))
    first = PREFLIGHT_SAMPLE // 2
    rng = np.random.default_rng(np.random.SeedSequence(experiment.seed))
    drawn = rng.choice(n - first, size=PREFLIGHT_SAMPLE - first, replace=False) + first
    return list(range(first)) + sorted(int(k) for k in drawn)


def preflight(experiment: Experiment) -> None:
    """Check what can fail before a run starts, in a time that does not grow with the sweep.

    Every controller can be made (its QP backend and solver are installed), and the
    scenario instances of :func:`preflight_instances` build: all of a sweep of up to
    :data:`PREFLIGHT_SAMPLE` instances, a sample of a larger one. An instance outside
    the sample that cannot be built is a failed run (its row says why), not a crash.

    Raises
    ------
    ExperimentError
        Naming the file and the key (an instance, a controller) at fault.

    Examples
    --------
    >>> from qpformation.experiment import load_experiment, preflight
    >>> preflight(load_experiment("paper"))            # raises if a run cannot start
    """
    for j, spec in enumerate(experiment.controllers):
        try:
            spec.make()
        except QPFormationError as exc:
            raise ExperimentError(f"{experiment.source}: controllers[{j}] ({spec.label}): "
                                  f"{exc}") from None
    for k in preflight_instances(experiment):
        experiment.scenario(k)
