import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import qpformation as qf  # noqa: E402
from qpformation.analysis import plot


@pytest.fixture(scope="module")
def paper_result():
    return qf.simulate(qf.scenarios.paper_line(duration=25.0), qf.ClosedFormSwitching())


def test_coordinates_draws_every_robot_and_shades_the_stop(paper_result, tmp_path):
    fig = plot.coordinates(paper_result, axis="y")
    ax = fig.axes[0]
    assert len(ax.lines) == 3
    np.testing.assert_array_equal(ax.lines[2].get_ydata(), paper_result.positions[:, 2, 1])
    spans = [p for p in ax.patches]
    assert len(spans) == 1
    x0, x1 = spans[0].get_x(), spans[0].get_x() + spans[0].get_width()
    assert (x0, x1) == pytest.approx((15.0, 22.0))
    fig.savefig(tmp_path / "f7.png")
    assert (tmp_path / "f7.png").stat().st_size > 1000
    plt.close(fig)
    with pytest.raises(qf.QPFormationError, match="axis"):
        plot.coordinates(paper_result, axis="z")


def test_snapshots_one_panel_per_time_with_circles_and_goal(paper_result):
    fig = plot.snapshots(paper_result, times=(0.0, 10.0, 20.0))
    visible = [a for a in fig.axes if a.get_visible()]
    assert len(visible) == 3
    circles = [p for p in visible[0].patches]
    assert len(circles) == 2  # R1 keeps R2, R2 keeps R3
    assert circles[0].get_radius() == pytest.approx(1.6)
    plt.close(fig)
    with pytest.raises(qf.QPFormationError):
        plot.snapshots(paper_result, times=())


def test_mode_timeline_image_is_the_modes(paper_result):
    fig = plot.mode_timeline(paper_result)
    img = fig.axes[0].images[0]
    np.testing.assert_array_equal(np.asarray(img.get_array()), paper_result.modes.T)
    plt.close(fig)


def test_constraint_values_draws_g_delta_and_zero(paper_result):
    fig = plot.constraint_values(paper_result)
    ax = fig.axes[0]
    ys = [ln.get_ydata() for ln in ax.lines]
    assert any(np.array_equal(y, paper_result.constraint_values[:, 0]) for y in ys)
    flat = {float(np.asarray(y)[0]) for y in ys if len(np.asarray(y)) == 2}
    assert 0.0 in flat and any(abs(y - (1.3**2 - 1.6**2)) < 1e-12 for y in flat)
    plt.close(fig)


def test_graphs_draws_gf_gc_and_h():
    sc = qf.scenarios.paper_fig1()
    g = [-1.0, -1.0, -1.0, -1.0, 0.2]  # R4->R5 violated: R5 loses its control edge
    fig = plot.graphs(sc.formation, sc.constraints, g=g)
    assert len(fig.axes) == 3
    H = qf.model.formation_graph_h(sc.formation, sc.constraints, g)
    assert not H.has_edge("R3", "R5") and H.has_edge("R4", "R5")
    plt.close(fig)


def test_animate_has_a_frame_per_every_samples_and_the_last(paper_result, tmp_path):
    anim = plot.animate(paper_result, every=100)
    frames = list(anim.new_frame_seq())
    assert frames[0] == 0 and frames[-1] == len(paper_result.t) - 1
    assert all(b - a <= 100 for a, b in zip(frames, frames[1:]))
    anim._func(frames[-1])
    title = anim._fig.axes[0].get_title()
    assert f"t = {paper_result.t[-1]:.1f} s" in title
    anim.save(tmp_path / "run.gif", writer="pillow")
    assert (tmp_path / "run.gif").stat().st_size > 1000
    plt.close(anim._fig)
    with pytest.raises(qf.QPFormationError, match="every"):
        plot.animate(paper_result, every=0)


def test_snapshots_draw_headings_of_car_like_robots():
    from matplotlib.quiver import Quiver

    res = qf.simulate(qf.scenarios.paper_line(robot="car", goal=(3.0, 6.0), duration=10.0),
                      qf.ClosedFormSwitching())
    fig = plot.snapshots(res, times=(10.0,))
    quivers = [c for c in fig.axes[0].collections if isinstance(c, Quiver)]
    assert len(quivers) == 1
    h = res.headings[-1]
    np.testing.assert_allclose(quivers[0].U, np.cos(h))
    np.testing.assert_allclose(quivers[0].V, np.sin(h))
    plt.close(fig)
    point = qf.simulate(qf.scenarios.paper_line(duration=1.0), qf.ClosedFormSwitching())
    fig = plot.snapshots(point, times=(1.0,))
    assert not [c for c in fig.axes[0].collections if isinstance(c, Quiver)]
    plt.close(fig)


def test_alpha_bound_draws_alpha_under_the_eq6_bound(paper_result):
    sc = qf.scenarios.paper_line(duration=25.0)
    bounds = qf.metrics.alpha_bounds(paper_result, sc)
    crit = paper_result.modes == qf.Mode.CRITICAL
    assert crit.any()
    assert np.isnan(bounds[~crit]).all() and not np.isnan(bounds[crit]).any()
    assert (paper_result.alpha[crit] < bounds[crit]).all()        # eq. 6, strictly
    fig = plot.alpha_bound(paper_result, sc)
    lines = fig.axes[0].lines
    robots_critical = int(crit.any(axis=0).sum())
    assert len(lines) == 2 * robots_critical
    plt.close(fig)
    with pytest.raises(qf.QPFormationError, match="robots"):
        qf.metrics.alpha_bounds(paper_result, qf.scenarios.paper_fig1())


def test_animate_moves_its_artists_instead_of_redrawing_the_axes(paper_result, tmp_path):
    from PIL import Image

    anim = plot.animate(paper_result, every=100, label="mine")
    ax = anim.figure.axes[0]
    before = list(ax.get_children())
    anim.draw_frame(len(paper_result.t) - 1)
    assert list(ax.get_children()) == before  # the same artists, moved
    assert ax.get_title() == f"mine — t = {paper_result.t[-1]:.1f} s"
    frames = list(anim.frames_rgba())
    assert len(frames) == len(list(anim.new_frame_seq())) and frames[0].shape[2] == 4
    assert not np.array_equal(frames[0], frames[-1])
    anim.save(tmp_path / "run.gif")
    with Image.open(tmp_path / "run.gif") as im:
        assert im.n_frames == len(frames) and im.info["duration"] == 50
    assert [p.name for p in tmp_path.iterdir()] == ["run.gif"]  # no temporary file left
    plt.close(anim.figure)


def test_mp4_needs_the_video_extra_and_says_so(paper_result, tmp_path, monkeypatch):
    import shutil
    import sys

    anim = plot.animate(paper_result, every=200)
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # not installed
    monkeypatch.setattr(shutil, "which", lambda name: None)
    with pytest.raises(qf.errors.MissingExtraError, match=r"pip install 'qpformation\[video\]'"):
        anim.save(tmp_path / "run.mp4")
    with pytest.raises(qf.InvalidInputError, match="give a .gif or .mp4"):
        anim.save(tmp_path / "run.avi")
    assert list(tmp_path.iterdir()) == []
    anim.save(tmp_path / "run.gif")  # a GIF needs nothing more
    plt.close(anim.figure)


def test_mp4_through_ffmpeg(paper_result, tmp_path):
    import importlib.util
    import shutil

    if importlib.util.find_spec("imageio_ffmpeg") is None and shutil.which("ffmpeg") is None:
        pytest.skip("no ffmpeg: pip install 'qpformation[video]' to run this test")
    anim = plot.animate(paper_result, every=50)
    anim.save(tmp_path / "run.mp4")
    head = (tmp_path / "run.mp4").read_bytes()[:12]
    assert head[4:8] == b"ftyp"
    plt.close(anim.figure)
