"""Shared fixtures: the hypothesis profile, the paper runs and the checkers of :mod:`support`."""

from __future__ import annotations

import atexit
import shutil
import tempfile
from collections.abc import Callable

import pytest
from hypothesis import HealthCheck, settings
from hypothesis.configuration import set_hypothesis_home_dir
from support import LawReport, SafetyReport, check_law, check_sampled

import qpformation as qf

# Hypothesis's caches in a temporary folder, and no example database: a test run leaves
# no .hypothesis/ in the checkout
_HYPOTHESIS_HOME = tempfile.mkdtemp(prefix="qpformation-hypothesis-")
set_hypothesis_home_dir(_HYPOTHESIS_HOME)
atexit.register(shutil.rmtree, _HYPOTHESIS_HOME, True)
settings.register_profile(
    "qpformation", derandomize=True, deadline=None, print_blob=True, database=None,
    suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("qpformation")



@pytest.fixture(scope="session")
def safety_checker() -> Callable[..., SafetyReport]:
    """The sampled filter's invariant checker (see :func:`check_sampled`)."""
    return check_sampled


@pytest.fixture(scope="session")
def law_checker() -> Callable[..., LawReport]:
    """The eqs. 3–6 checker (see module docstring)."""
    return check_law


@pytest.fixture(scope="session")
def paper_run() -> qf.SimResult:
    """The §VI experiment with the closed-form law, ``k = 1``."""
    return qf.simulate(qf.scenarios.paper_line(), qf.ClosedFormSwitching(gain=1.0))


@pytest.fixture(scope="session")
def fig1_stop_run() -> qf.SimResult:
    """The Fig. 1 graphs with R4 stopped for 8 s from t = 5 s, closed-form law, ``k = 1``."""
    scenario = qf.scenarios.paper_fig1(faults=[qf.Stop("R4", start=5.0, duration=8.0)])
    return qf.simulate(scenario, qf.ClosedFormSwitching(gain=1.0))
