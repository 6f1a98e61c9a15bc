"""The simulator: one step machinery for lone, batched and step-by-step runs, and their results.

:func:`simulate` runs one scenario, :func:`simulate_batch` (and
:func:`simulate_batch_iter`) many as one team, each with its lone run's result, and
:class:`FormationEnv` steps one from the caller; all three drive one
:class:`~.stepper.Stepper` with the runtime sensors of :mod:`.sensors`. A run's
arrays and metadata are a :class:`SimResult`. :class:`~.vector.VectorStepper` steps
many runs as one team from the caller, each on its own clock (the vector environment's
engine).
"""

from __future__ import annotations

from .batch import simulate_batch, simulate_batch_iter
from .result import SimResult
from .run import simulate
from .stepped import FormationEnv

__all__ = ["FormationEnv", "SimResult", "simulate", "simulate_batch", "simulate_batch_iter"]
