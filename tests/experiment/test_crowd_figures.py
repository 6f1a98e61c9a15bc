"""A crowd's figures are its snapshots alone; a team's are all four."""

from __future__ import annotations

import qpformation as qf
from qpformation.experiment.figures import CROWD_FIGURES, run_figures


def test_a_crowd_gets_its_snapshots_alone_and_a_team_every_figure(tmp_path):
    crowd = qf.simulate(qf.scenarios.circle_swap(n=CROWD_FIGURES + 1, duration=0.1),
                        qf.QPSafetyFilter(safety="sampled"))
    assert [p.name for _, p in run_figures(crowd, tmp_path, "crowd", "c_")] == [
        "c_fig6_snapshots.png"]
    team = qf.simulate(qf.scenarios.circle_swap(n=4, duration=0.1),
                       qf.QPSafetyFilter(safety="sampled"))
    assert len(run_figures(team, tmp_path, "team", "t_")) == 4
