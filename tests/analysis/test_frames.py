"""TeamFrame: a team drawn from arrays into an RGB picture; TeamWindow shows such pictures."""

from __future__ import annotations

import matplotlib
import numpy as np
import pytest

import qpformation as qf
from qpformation.analysis.frames import TeamFrame, TeamWindow

matplotlib.use("Agg")


def _red(frame):
    """Pixels of the violated-edge colour (#d62728)."""
    return int(np.sum(np.all(np.abs(frame.astype(int) - [214, 39, 40]) < 12, axis=-1)))


def test_a_frame_is_an_rgb_picture_that_shows_what_is_violated():
    sc = qf.scenarios.paper_line()
    frame = TeamFrame(sc, width=320, height=240)
    q = sc.initial_positions()
    safe = np.zeros(3, dtype=int)
    kept = frame.draw(q, safe, sc.network.constraint_values(q), 0.0)
    assert kept.shape == (240, 320, 3) and kept.dtype == np.uint8
    far = q.copy()
    far[0, 1] += 1.0                                  # R1 2 m from R2: beyond 1.6 m
    g = sc.network.constraint_values(far)
    assert g[0] > 0 >= g[1]
    broken = frame.draw(far, safe, g, 1.0)
    assert _red(broken) > _red(kept) + 25
    assert not np.array_equal(kept, broken)
    again = frame.draw(q, safe, sc.network.constraint_values(q), 0.0)
    np.testing.assert_array_equal(again, kept)        # nothing left over between frames
    frame.close()


def test_headings_and_obstacles_are_drawn():
    sc = qf.scenarios.paper_line(robot="unicycle")
    frame = TeamFrame(sc)
    q = sc.initial_positions()
    g = sc.network.constraint_values(q)
    a = frame.draw(q, np.zeros(3, dtype=int), g, 0.0, headings=np.zeros(3))
    b = frame.draw(q, np.zeros(3, dtype=int), g, 0.0, headings=np.full(3, np.pi / 2))
    assert not np.array_equal(a, b)


def test_a_window_takes_frames_without_a_display():
    sc = qf.scenarios.paper_line()
    q = sc.initial_positions()
    picture = TeamFrame(sc).draw(q, np.zeros(3, dtype=int), sc.network.constraint_values(q),
                                 0.0)
    window = TeamWindow(fps=20)
    window.show(picture)
    window.show(picture)
    window.close()
    window.close()


def test_bad_input_is_named():
    sc = qf.scenarios.paper_line()
    with pytest.raises(qf.InvalidInputError, match="Scenario"):
        TeamFrame("paper_line")
    with pytest.raises(qf.InvalidInputError, match="width"):
        TeamFrame(sc, width=8)
    with pytest.raises(qf.InvalidInputError, match="height"):
        TeamFrame(sc, height=1.5)
    with pytest.raises(qf.InvalidInputError, match="fps"):
        TeamWindow(fps=0)
