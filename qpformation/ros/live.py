"""A stepped run streamed as it runs: the messages of an export, one sample at a time.

:func:`stream` wraps a :class:`~qpformation.FormationEnv` (or makes the PettingZoo env
of :mod:`qpformation.envs` stream through its own) so that each ``reset()`` sends the
world's markers and the metadata and each ``step()`` the sample it stepped from:
poses, commands, velocities, constraint values, modes and markers, stamped by the
simulation clock. The sink is any object with ``write(messages)``;
:func:`foxglove_server` starts the Foxglove WebSocket one (``pip install
"qpformation[live]"``). Nothing here is needed to step a run without a view.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from typing import Any, Protocol

import numpy as np

from .. import _validate as v
from ..errors import InvalidTypeError
from ..sim.stepped import FormationEnv
from .messages import Layout, Message, Sample, latched_messages, sample_messages

__all__ = ["Sink", "Streamed", "foxglove_server", "stream"]


class Sink(Protocol):
    """Where a live view's messages go."""

    def write(self, messages: Iterable[Message]) -> None:
        """Send ``(topic, msgtype, stamp [ns], message dict)`` tuples in time order."""


class Streamed:
    """A :class:`~qpformation.FormationEnv` whose samples go to a sink as it steps.

    Every attribute but :meth:`reset` and :meth:`step` is the env's own.

    Parameters
    ----------
    env : FormationEnv
    sink : Sink
    start : float
        The stamp [s] of ``t = 0``.
    pace : float, optional
        Simulated seconds per wall-clock second: each step waits until its sample's
        time has come (None: as fast as it runs).
    """

    def __init__(self, env: FormationEnv, sink: Sink, start: float = 0.0,
                 pace: float | None = None):
        if not isinstance(env, FormationEnv):
            raise InvalidTypeError(f"stream takes a FormationEnv, got {type(env).__name__}")
        if not callable(getattr(sink, "write", None)):
            raise InvalidTypeError(f"stream: the sink must have write(messages), got {sink!r}")
        self.env, self.sink = env, sink
        self.start = v.real(start, "stream: start")
        self.pace = None if pace is None else v.real(pace, "stream: pace", positive=True)
        self.layout = Layout.from_scenario(env.scenario, {"controller": {
            "name": getattr(env.controller, "name", "commands")}}, self.start)
        self._wall0 = 0.0

    def __getattr__(self, name: str) -> Any:
        return getattr(self.env, name)

    def reset(self, *args: Any, **kwargs: Any) -> Any:
        """:meth:`FormationEnv.reset`, then the world's markers and the metadata."""
        views = self.env.reset(*args, **kwargs)
        self._wall0 = time.monotonic()
        self.sink.write(latched_messages(self.layout, self.start))
        return views

    def step(self, commands: Any = None) -> Any:
        """:meth:`FormationEnv.step`, then the messages of the sample it stepped from."""
        env = self.env
        q, heads = env.positions, env.headings
        views, info = env.step(commands)
        out = info["output"]
        g = env.network.constraint_values(q)
        self.sink.write(sample_messages(self.layout, Sample(
            info["t"], q, np.asarray(out.u, dtype=float), info["velocity"],
            np.asarray(out.modes), g, heads), self.start))
        if info["done"]:                       # the last sample: recorded, never applied
            last = env.result()
            self.sink.write(sample_messages(self.layout, Sample(
                env.t, info["positions"], last.commands[-1], np.zeros_like(q),
                last.modes[-1], info["constraint_values"], env.headings), self.start))
        if self.pace is not None:
            wait = self._wall0 + (info["t"] + env.scenario.dt) / self.pace - time.monotonic()
            if wait > 0:
                time.sleep(wait)
        return views, info


def stream(env: Any, sink: Sink, start: float = 0.0, pace: float | None = None) -> Any:
    """Make a stepped run stream to ``sink`` as it runs.

    Parameters
    ----------
    env : FormationEnv or the PettingZoo env of :func:`qpformation.envs.parallel_env`
    sink : Sink
        E.g. :func:`foxglove_server`'s.
    start : float
        The stamp [s] of ``t = 0``.
    pace : float, optional
        Simulated seconds per wall-clock second (None: no waiting).

    Returns
    -------
    Streamed or the PettingZoo env
        A :class:`Streamed` env; a PettingZoo env is returned itself, streaming
        through its own ``reset``/``step``.
    """
    if isinstance(env, FormationEnv):
        return Streamed(env, sink, start, pace)
    inner = getattr(env, "env", None)
    if isinstance(inner, FormationEnv):
        env.env = Streamed(inner, sink, start, pace)
        return env
    raise InvalidTypeError(f"stream takes a FormationEnv or a qpformation.envs env, got "
                           f"{type(env).__name__}")


def foxglove_server(host: str = "127.0.0.1", port: int = 8765, distro: str = "jazzy") -> Any:
    """A Foxglove WebSocket server to stream to (:class:`~.foxglove_.FoxgloveSink`).

    Connect Foxglove to ``ws://HOST:PORT``. Needs ``pip install "qpformation[live]"``.
    """
    from .foxglove_ import FoxgloveSink  # the live extra, loaded when used

    return FoxgloveSink(host, port, distro)
