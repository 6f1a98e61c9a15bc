"""The team in motion: an animation of a run, written as a GIF or an MP4."""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.animation import FuncAnimation
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle
from PIL import Image

from ..errors import InvalidInputError, MissingExtraError
from ..model.modes import Mode
from ..sim.result import SimResult
from .drawing import MODE_COLORS, NAMED_ROBOTS, draw_obstacles, edge_radii, team_extent

__all__ = ["TeamAnimation", "animate", "check_video_path"]


class _Team:
    """The artists of one team picture, drawn once and moved frame by frame."""

    def __init__(self, ax: Axes, result: SimResult, radii: dict[int, float]):
        self.result = result
        q = result.positions[0]
        draw_obstacles(ax, result)
        self.trails = [ax.plot(q[i:i + 1, 0], q[i:i + 1, 1], color="0.7", lw=0.8,
                               zorder=1)[0] for i in range(len(result.robots))]
        self.circles = {i: Circle(tuple(q[i]), rad, fill=False, ls="--", lw=0.8, color="0.4")
                        for i, rad in radii.items()}
        for circle in self.circles.values():
            ax.add_patch(circle)
        self.dots = ax.scatter(q[:, 0], q[:, 1], s=40, zorder=3, edgecolors="k",
                               linewidths=0.5)
        head = result.headings
        # heading arrows for the robots that turn (not a mixed team's point robots)
        self.turns = np.array([m != "SingleIntegrator" for m in result.models], dtype=bool)
        self.arrows = None if head is None or not self.turns.any() else ax.quiver(
            q[self.turns, 0], q[self.turns, 1], np.cos(head[0][self.turns]),
            np.sin(head[0][self.turns]), angles="xy", scale_units="xy", scale=2.5,
            width=0.012, color="k", zorder=4)
        self.names = [ax.annotate(r, tuple(q[i]), textcoords="offset points", xytext=(5, 4),
                                  fontsize=8) for i, r in enumerate(result.robots)
                      ] if len(result.robots) <= NAMED_ROBOTS else []
        g = result.goal.reshape(-1, 2)                       # one goal per team
        ax.plot(g[:, 0], g[:, 1], marker="*", ms=14 if len(g) == 1 else 6, color="gold",
                mec="k", zorder=2, ls="none")

    def update(self, k: int) -> list[Any]:
        """Move every artist to sample ``k``; return the artists that changed."""
        res = self.result
        q = res.positions[k]
        for i, line in enumerate(self.trails):
            line.set_data(res.positions[: k + 1, i, 0], res.positions[: k + 1, i, 1])
        for i, circle in self.circles.items():
            circle.set_center(tuple(q[i]))
        self.dots.set_offsets(q)
        self.dots.set_facecolor([MODE_COLORS[Mode(int(m))] for m in res.modes[k]])
        changed: list[Any] = [*self.trails, *self.circles.values(), self.dots, *self.names]
        if self.arrows is not None and res.headings is not None:
            h = res.headings[k][self.turns]
            self.arrows.set_offsets(q[self.turns])
            self.arrows.set_UVC(np.cos(h), np.sin(h))
            changed.append(self.arrows)
        for i, name in enumerate(self.names):
            name.xy = tuple(q[i])
        return changed


class TeamAnimation(FuncAnimation):
    """The animation :func:`animate` returns; :meth:`save` picks its writer by file type.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import qpformation as qf
    >>> result = qf.simulate(qf.scenarios.paper_line(duration=1.0), qf.ClosedFormSwitching())
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "run.gif"
    >>> qf.plot.animate(result, every=10).save(path)
    >>> path.exists()
    True
    """

    def __init__(self, fig: Figure, draw: Any, *, fps: float, **kwargs: Any):
        super().__init__(fig, draw, **kwargs)
        self.fps = fps
        self.figure = fig
        self.draw_frame = draw

    def frames_rgba(self) -> Iterator[np.ndarray]:
        """Every frame as an ``(height, width, 4)`` uint8 array, drawn by blitting.

        The axes, ticks and goal are drawn once; each frame restores them and draws
        only the artists that move.
        """
        self._draw_was_started = True  # rendered: matplotlib's "never rendered" warning is moot
        fig = self.figure
        canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
        frames = list(self.new_frame_seq())
        moving = list(self.draw_frame(frames[0]))
        for artist in moving:
            artist.set_animated(True)
        try:
            canvas.draw()
            background = canvas.copy_from_bbox(fig.bbox)
            for k in frames:
                self.draw_frame(k)
                canvas.restore_region(background)
                for artist in moving:
                    fig.draw_artist(artist)
                yield np.array(canvas.buffer_rgba())
        finally:
            for artist in moving:
                artist.set_animated(False)

    def save(self, filename: Any, writer: Any = None, *args: Any, **kwargs: Any) -> None:
        """Write the animation to ``filename``.

        Without ``writer``: a ``.gif`` is written by Pillow, an ``.mp4`` (H.264) by
        ffmpeg from the ``video`` extra (``pip install 'qpformation[video]'``, which
        installs ``imageio-ffmpeg``) or an ``ffmpeg`` on the ``PATH``; both play at
        ``fps`` frames per second. With a ``writer``, every argument goes to
        :meth:`matplotlib.animation.Animation.save` untouched.

        The file is written under a temporary name and renamed when complete.

        Raises
        ------
        InvalidInputError
            Another file type without a ``writer``.
        MissingExtraError
            An ``.mp4`` without ffmpeg; the message names the extra.
        """
        if writer is not None or args or kwargs:
            super().save(filename, writer, *args, **kwargs)
            return
        path = Path(filename)
        kind = check_video_path(path)
        tmp = path.with_name(f".{path.name}.tmp")  # written whole, then renamed
        try:
            if kind == "gif":
                self._save_gif(tmp)
            else:
                self._save_mp4(tmp)
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)

    def _save_gif(self, path: Path) -> None:
        images = [Image.fromarray(f).convert("RGB") for f in self.frames_rgba()]
        sample = images[:: max(1, len(images) // 12)]  # one palette from many frames
        strip = Image.new("RGB", (images[0].width, images[0].height * len(sample)))
        for j, im in enumerate(sample):
            strip.paste(im, (0, j * im.height))
        palette = strip.quantize(colors=255)
        images = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
        images[0].save(path, format="GIF", save_all=True, append_images=images[1:], loop=0,
                       duration=round(1000.0 / self.fps), optimize=False)

    def _save_mp4(self, path: Path) -> None:
        exe = _ffmpeg()
        frames = self.frames_rgba()
        first = next(frames)
        h, w = first.shape[:2]
        cmd = [exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgba",
               "-s", f"{w}x{h}", "-r", f"{self.fps:g}", "-i", "-",
               "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-vcodec", "libx264",
               "-pix_fmt", "yuv420p", "-f", "mp4", str(path)]
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
        assert proc.stdin is not None
        try:
            proc.stdin.write(first.tobytes())
            for frame in frames:
                proc.stdin.write(frame.tobytes())
        finally:
            proc.stdin.close()
            err = ""
            if proc.stderr is not None:
                err = proc.stderr.read().decode(errors="replace")
                proc.stderr.close()
            proc.wait()
        if proc.returncode != 0:
            raise InvalidInputError(f"ffmpeg could not write {path}: {err.strip()[-300:]}")


def check_video_path(path: str | Path) -> str:
    """``"gif"`` or ``"mp4"`` for a file :meth:`TeamAnimation.save` can write.

    Raises
    ------
    InvalidInputError
        Another suffix, or a folder that does not exist or is not writable.
    MissingExtraError
        An ``.mp4`` and no ffmpeg (the ``video`` extra).

    Examples
    --------
    >>> import qpformation as qf
    >>> qf.plot.check_video_path("run.gif")
    'gif'
    """
    folder = Path(path).parent
    if not folder.is_dir():
        raise InvalidInputError(f"animation file {str(path)!r}: its folder {str(folder)!r} "
                                "does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InvalidInputError(f"animation file {str(path)!r}: cannot write in its folder "
                                f"{str(folder)!r} (permission denied)")
    suffix = Path(path).suffix.lower()
    if suffix == ".gif":
        return "gif"
    if suffix == ".mp4":
        _ffmpeg()
        return "mp4"
    raise InvalidInputError(f"animation file {str(path)!r}: give a .gif or .mp4 file (or a "
                            "matplotlib writer)")


def _ffmpeg() -> str:
    """The ffmpeg executable: the ``video`` extra's, else one on the ``PATH``."""
    try:
        import imageio_ffmpeg
    except ImportError:
        found = shutil.which("ffmpeg")
        if found:
            return found
        raise MissingExtraError("saving an .mp4 needs ffmpeg: pip install "
                                "'qpformation[video]' (imageio-ffmpeg), or save a .gif"
                                ) from None
    return str(imageio_ffmpeg.get_ffmpeg_exe())


def animate(result: SimResult, every: int = 10, interval: float = 50.0,
            label: str | None = None) -> TeamAnimation:
    """The run as an animation, one frame every ``every`` samples (and the last one).

    The team is drawn once and its artists are moved from frame to frame. Save it
    with ``.save("run.gif")`` (Pillow) or ``.save("run.mp4")`` (the ``video``
    extra): :meth:`TeamAnimation.save`.

    Parameters
    ----------
    result : SimResult
    every : int
        Samples between frames (10 samples of 0.05 s = one frame per 0.5 s of run).
    interval : float
        Delay between frames when played [ms] (a saved file plays at 1000/interval
        frames per second).
    label : str, optional
        The run's name in the title (default: the controller's name).

    Examples
    --------
    >>> import qpformation as qf
    >>> result = qf.simulate(qf.scenarios.paper_line(duration=1.0), qf.ClosedFormSwitching())
    >>> animation = qf.plot.animate(result, every=5)
    >>> type(animation).__name__
    'TeamAnimation'
    >>> import tempfile, pathlib
    >>> animation.save(pathlib.Path(tempfile.mkdtemp()) / "run.gif")   # Pillow writes GIFs
    """
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise InvalidInputError(f"animate: every must be an integer >= 1, got {every!r}")
    if isinstance(interval, bool) or not isinstance(interval, (int, float)) or \
            not interval > 0:
        raise InvalidInputError(f"animate: interval must be a number > 0 [ms], got "
                                f"{interval!r}")
    frames = list(range(0, len(result.t), every))
    if frames[-1] != len(result.t) - 1:
        frames.append(len(result.t) - 1)
    radii = edge_radii(result)
    lo, hi = team_extent(result, radii)
    fig, ax = plt.subplots(figsize=(5.0, 5.0), layout="constrained")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    team = _Team(ax, result, radii)
    name = label or result.controller
    title = ax.set_title(f"{name} — t = {result.t[-1]:.1f} s", fontsize=9)
    fig.canvas.draw()              # lay the axes out once, for the longest title ...
    fig.set_layout_engine("none")  # ... and keep that layout for every frame

    def draw(k: int) -> list[Any]:
        title.set_text(f"{name} — t = {result.t[k]:.1f} s")
        return [*team.update(k), title]

    return TeamAnimation(fig, draw, frames=frames, interval=interval, blit=False,
                         fps=1000.0 / interval)
