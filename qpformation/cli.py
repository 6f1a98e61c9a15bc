"""The ``qpformation`` command: compare controllers, run one run, export runs, list, bench.

Bad input ends with a one-line error on stderr and exit status 2; Ctrl-C with one
line and exit status 130.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import sys
import textwrap
import warnings
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, NoReturn, TextIO

from ._signals import INTERRUPTED_STATUS, interrupts_as_usual
from ._text import WIDTH, text_table
from ._validate import legal_path
from ._version import __version__
from .analysis.animation import animate, check_video_path
from .bench import laws as bench
from .bench.crowd import crowd_rows
from .controllers import controller_names
from .errors import ExperimentError, InvalidInputError, QPFormationError, WorkerDiedWarning
from .experiment.build import load_experiment
from .experiment.comparison import compare
from .experiment.executors import Interrupted
from .experiment.files import shipped_experiments
from .experiment.single import run_single
from .experiment.summary import METRICS, comparison_table, format_value, headlines, scope
from .experiment.tables import TABLES, markdown, table
from .qp import available_backends
from .ros.folders import export_compare, export_result

__all__ = ["build_parser", "main"]

_EPILOG = """\
examples:
  qpformation compare paper --out results/paper
      the paper's §VI experiment under every controller (tables, figures, report.html)
  qpformation compare sweep --out results/sweep --jobs 2
      200 random formations; add --resume to finish an interrupted one
  qpformation run sweep --controller qp-exact --instance 63
      one run of the sweep alone, with its figures
  qpformation run paper --video paper.gif
      one run and its animation (.mp4 needs: pip install 'qpformation[video]')
  qpformation table results/montecarlo --kind safety
      a compare folder's safety table (--kind world: a world's collisions and hits)
  qpformation export results/paper/runs/0000-closed-form.npz --to paper.mcap
      a run as ROS 2 messages: one MCAP file, or a rosbag2 bag (--to paper_bag/)
  qpformation list
      the shipped experiments, the controllers and the QP backends installed here

An experiment is a shipped name (qpformation list) or a TOML file. Nothing in an
output folder is ever replaced silently: see qpformation compare --help.
"""


def _headless() -> None:
    """Draw figures without a display: the command only writes PNG files."""
    import matplotlib

    matplotlib.use("Agg")


def _progress(args: argparse.Namespace) -> bool:
    return not args.no_progress and not args.quiet and sys.stderr.isatty()


@contextlib.contextmanager
def _worker_deaths_in_one_line() -> Iterator[None]:
    """Each :class:`WorkerDiedWarning` as one line on stderr, every time (others as usual)."""
    with warnings.catch_warnings():
        warnings.simplefilter("always", WorkerDiedWarning)
        shown = warnings.showwarning

        def show(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                 file: TextIO | None = None, line: str | None = None) -> None:
            if issubclass(category, WorkerDiedWarning):
                print(f"qpformation: warning: {message}", file=sys.stderr)
            else:
                shown(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        yield


def _cmd_compare(args: argparse.Namespace) -> int:
    """``qpformation compare``: 0, 2 (a one-line error) or 130 (interrupted, runs kept)."""
    _headless()
    experiment = load_experiment(args.experiment)
    if args.scheduler is not None and args.jobs is not None:
        raise InvalidInputError("--jobs does not apply with --scheduler (the cluster's "
                                "workers run the runs); drop one")
    try:
        with _worker_deaths_in_one_line():
            res = compare(experiment, args.out, jobs=args.jobs, scheduler=args.scheduler,
                          resume=args.resume, force=args.force, progress=_progress(args),
                          batch_size=args.batch_size)
    except Interrupted as exc:
        print(f"qpformation: {exc}", file=sys.stderr)
        return INTERRUPTED_STATUS
    if args.quiet:
        return 0
    labels = [c.label for c in experiment.controllers]
    if res.up_to_date:
        print(f"{experiment.name}: up to date: {res.out} holds all {res.skipped} runs of this "
              "experiment; nothing was run or written (--force reruns it, moving these aside)")
    else:
        if res.moved_to is not None:
            print(f"moved the previous results of {res.out} to {res.moved_to}")
        print(f"{experiment.name}: {res.ran} runs in {res.wall_time:.1f} s"
              + (f" ({res.skipped} already done)" if res.skipped else ""))
    print(comparison_table(res.runs, res.summary, labels, experiment.is_sweep))
    for h in headlines(res.runs, labels):
        print(f"  {h['controller']}: {h['entered_unsafe']} of {h['runs'] - h['failed']} runs "
              f"entered the unsafe region; worst g = {format_value(h['worst_g'])}"
              + (f"; {h['failed']} failed" if h["failed"] else ""))
    for p in res.files:
        print(f"wrote {p}")
    return 0


_RUN_METRICS = ("max_g", "max_distance", "max_distance_ratio", "broken_steps", "obstacle_hits",
                "collisions", "violation_time", "time_critical", "mode_switches",
                "lead_at_goal", "lead_time_to_goal", "lead_goal_distance",
                "final_formation_error", "control_effort", "control_time_max")
"""The metrics ``qpformation run`` prints (those with a value); ``run.json`` has them all."""


def _run_summary(row: Mapping[str, Any], title: str, files: Sequence[Any]) -> list[str]:
    """What ``qpformation run`` prints: at most 25 lines of at most 100 characters.

    The title, a table of :data:`_RUN_METRICS` that have a value (with their units),
    where the other metrics are, and the files written, several to a line.

    Parameters
    ----------
    row : mapping
        The run's row (``run.json``).
    title : str
        The first line.
    files : sequence of Path
        The files the run wrote (their folder is named once).

    Examples
    --------
    >>> from pathlib import Path
    >>> from qpformation.cli import _run_summary
    >>> lines = _run_summary({"max_g": -0.2, "lead_at_goal": True}, "paper, closed-form",
    ...                      [Path("out/run.json"), Path("out/result.npz")])
    >>> print("\\n".join(lines))
    paper, closed-form
    metric        value  unit
    ------------  -----  ----
    max_g          -0.2  m²
    lead_at_goal      1
    every metric, per robot and per edge: out/run.json
    wrote out/: run.json, result.npz
    """
    shown = [k for k in _RUN_METRICS if k in row and format_value(row[k]) not in ("nan", "–")]
    rows = [["metric", "value", "unit"]] + [[k, format_value(row[k]), METRICS[k].unit]
                                            for k in shown]
    lines = [title[:WIDTH]] + text_table(rows, align="lrl").splitlines()
    paths = [Path(f) for f in files]
    json_file = next((p for p in paths if p.name == "run.json"), None)
    if json_file is not None:
        lines += textwrap.wrap(f"every metric, per robot and per edge: {json_file}", WIDTH,
                               subsequent_indent="  ")
    if paths:
        folders = {p.parent for p in paths}
        names = ([p.name for p in paths] if len(folders) == 1 else [str(p) for p in paths])
        where = f"{folders.pop()}/: " if len(folders) == 1 else ""
        lines += textwrap.wrap(f"wrote {where}" + ", ".join(names), WIDTH,
                               subsequent_indent="  ", break_on_hyphens=False)
    return lines


def _cmd_run(args: argparse.Namespace) -> int:
    """``qpformation run``: 0, 1 (the run failed), 2 (a one-line error)."""
    _headless()
    experiment = load_experiment(args.target)
    label = args.controller if args.controller is not None else experiment.controllers[0].label
    labels = [c.label for c in experiment.controllers]
    if label not in labels:
        by_name = [c.label for c in experiment.controllers if c.name == label]
        if not by_name:
            raise ExperimentError(f"{experiment.source}: --controller {label!r} is not in the "
                                  f"experiment; controllers are {labels}")
        label = by_name[0]
    if args.instance is not None and not experiment.is_sweep:
        raise ExperimentError(f"{experiment.source}: --instance does not apply: experiment "
                              f"{experiment.name!r} has one scenario instance (no [sweep]); "
                              "drop --instance")
    instance = args.instance or 0
    if args.video is not None:
        check_video_path(args.video)  # before the run: a wrong suffix or no ffmpeg
    done = run_single(experiment, label, instance, args.out)
    row = done.row
    if done.result is None:
        print(f"qpformation: run failed: {row['error']}", file=sys.stderr)
        return 1
    if args.video is not None:
        animate(done.result, label=label).save(args.video)
        done.files.append(Path(args.video))
    if args.quiet:
        return 0
    title = (f"{experiment.name}, instance {instance} (seed {row['seed']}), {label}: "
             f"{row['scenario']}, {row['robots']} robots")
    print("\n".join(_run_summary(row, title, done.files)))
    return 0


def _cmd_list(args: argparse.Namespace) -> int:
    """``qpformation list``: shipped experiments, controllers, QP backends here.

    With ``-q``, the experiment names alone, one per line.
    """
    shipped = shipped_experiments()
    if args.quiet:
        for name in shipped:
            print(name)
        return 0
    print("shipped experiments (qpformation compare NAME --out DIR; qpformation run NAME):")
    width = max((len(n) for n in shipped), default=0)
    for name, path in shipped.items():
        try:
            ex = load_experiment(path)
        except QPFormationError as exc:
            print(f"  {name:<{width}}  (cannot be loaded here: {exc})")
            continue
        size = scope(ex, seed=False) if ex.is_sweep else f"{len(ex.controllers)} controllers"
        print(f"  {name:<{width}}  {ex.description.strip() or '-'}")
        print(f"  {'':<{width}}  {size}; controllers: "
              f"{', '.join(c.label for c in ex.controllers)}")
    print(f"controllers: {', '.join(controller_names())} (qp-qpsolvers:SOLVER, "
          "qp-cvxpy:SOLVER name a solver)")
    print(f"QP backends available here: {', '.join(available_backends(solvers=True))}")
    return 0


def _cmd_table(args: argparse.Namespace) -> int:
    """``qpformation table DIR --kind KIND``: a compare folder's table, as Markdown."""
    print(markdown(table(args.folder, args.kind, args.reference)))
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    """``qpformation export RESULT --to PATH``: 0 or 2 (a one-line error)."""
    options = dict(force=args.force, start=args.start, distro=args.distro,
                   storage=args.storage)
    source = Path(args.result)
    if source.is_dir() and (source / "runs.csv").exists():
        fmt = "mcap" if args.format is None else args.format
        done = export_compare(source, args.to, count=args.worst or 1, fmt=fmt, **options)
    else:
        if args.worst is not None:
            raise InvalidInputError(f"--worst applies to a compare folder; {source} is a run's "
                                    "result (drop --worst)")
        if args.format is not None and (args.format == "mcap") != args.to.endswith(".mcap"):
            raise InvalidInputError(f"--format {args.format} does not match --to {args.to}: "
                                    "an MCAP file's name ends in .mcap, a bag folder's does not")
        done = [export_result(source, args.to, **options)]
    if not args.quiet:
        for e in done:
            print(f"wrote {e.path} ({e.label}: {e.samples} samples, {e.size / 1e6:.2f} MB)")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.envs:
        from .bench import envs_  # Gymnasium and PettingZoo: the envs extra

        envs_.main()
        return 0

    bad = [n for n in args.sizes if n < 1]
    if bad:
        raise InvalidInputError(f"--sizes: team sizes must be at least 1, got {bad[0]}")
    if args.repeats is not None and args.repeats < 1:
        raise InvalidInputError(f"--repeats must be at least 1, got {args.repeats}")

    if args.crowd:
        bench.print_rows(crowd_rows(args.sizes), "dense crowds, the sampled filter's step "
                                                 "against ORCA's (median per step):")
        return 0
    bench.main(sizes=args.sizes, repeats=args.repeats, qp=not args.no_qp, batch=args.batch,
               scale=args.scale)
    return 0


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr and exit status 2."""

    def error(self, message: str) -> NoReturn:
        """Print ``qpformation COMMAND: error: MESSAGE`` (one line) and exit 2."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``qpformation`` command."""
    p = _Parser(
        prog="qpformation", epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Formation control with configuration-space constraints (Pereira, Das, "
                    "Kumar, Campos, IROS 2003): run and compare the closed-form switched law "
                    "and the QP safety filter on experiment files.")
    p.add_argument("--version", action="store_true",
                   help="print the version and exit (alone: no command)")
    quiet = _Parser(add_help=False)
    loud = quiet.add_mutually_exclusive_group()
    loud.add_argument("-q", "--quiet", action="store_true",
                      help="print nothing but errors (no progress bar, no tables)")
    loud.add_argument("-v", "--verbose", action="count", default=0,
                      help="also show the library's log on stderr: -v what it does and "
                           "writes, -vv each run")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    r = sub.add_parser("run", parents=[quiet], help="one run of an experiment: its metrics "
                       "and figures", description="One run of an experiment (one controller, "
                       "one scenario instance): prints its metrics and writes its "
                       "trajectories (result.npz), its row (run.json) and its figures.")
    r.add_argument("target", metavar="EXPERIMENT",
                   help="a shipped experiment's name (qpformation list) or a TOML file")
    r.add_argument("--out", help="output folder (default results/run-NAME-LABEL-K; never a "
                   "compare folder)")
    r.add_argument("--controller", help="controller label or name (default: the experiment's "
                   "first)")
    r.add_argument("--instance", type=int, default=None,
                   help="scenario instance of a sweep (default 0; sweeps only)")
    r.add_argument("--video", metavar="FILE", help="also write the run as an animation: a "
                   ".gif (Pillow) or an .mp4 (needs the video extra: pip install "
                   "'qpformation[video]')")
    r.set_defaults(func=_cmd_run)
    c = sub.add_parser("compare", parents=[quiet], help="every controller of an experiment "
                       "on its scenario instances", description="Every controller of an "
                       "experiment on every scenario instance (or on the first N, for a "
                       "controller with instances = N): runs.csv, summary.csv, "
                       "summary.md, figures, report.html and experiment.json in --out. "
                       "Nothing there is lost: a folder that already holds all of this "
                       "experiment's results is up to date and left alone; part of them needs "
                       "--resume; another experiment's results need --force, which moves them "
                       "to OUT.old-N; a folder holding other files is refused. Ctrl-C keeps "
                       "every finished run.")
    c.add_argument("experiment", metavar="EXPERIMENT",
                   help="a shipped experiment's name (qpformation list) or a TOML file")
    c.add_argument("--out", required=True, help="output folder")
    c.add_argument("--jobs", type=int, default=None, help="worker processes (default: cores)")
    c.add_argument("--scheduler", default=None, help="address of a Dask distributed scheduler")
    c.add_argument("--batch-size", type=int, default=None, metavar="N",
                   help="instances of one controller simulated together as one batch "
                        "(default: chosen from --jobs and the number of runs)")
    how = c.add_mutually_exclusive_group()
    how.add_argument("--resume", action="store_true",
                     help="keep the runs already in --out and run the others")
    how.add_argument("--force", action="store_true",
                     help="move the results already in --out aside (to DIR.old-N) and start "
                          "over")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    c.set_defaults(func=_cmd_compare)
    lst = sub.add_parser("list", parents=[quiet], help="the shipped experiments, the "
                         "controllers and the QP backends available here")
    lst.set_defaults(func=_cmd_list)
    t = sub.add_parser("table", help="a table of a compare folder: safety, or a world's "
                       "constraint kinds", description="A table of a compare folder, from "
                       "its runs.csv (and experiment.toml), printed as Markdown: --kind "
                       "safety splits the runs by sensing (the Monte Carlo's table), --kind "
                       "world counts collisions, obstacle hits and range violations (the "
                       "forest's).")
    t.add_argument("folder", metavar="DIR", help="a folder written by qpformation compare")
    t.add_argument("--kind", choices=sorted(TABLES), default="safety",
                   help="which table (default safety)")
    t.add_argument("--reference", default="closed-form",
                   help="the controller the others are compared with (default closed-form)")
    t.set_defaults(func=_cmd_table)
    e = sub.add_parser("export", parents=[quiet], help="a run as ROS 2 messages: an MCAP file "
                       "or a rosbag2 bag", description="A run as ROS 2 messages (needs "
                       "pip install 'qpformation[ros]'): each robot's pose, command and "
                       "velocity, the constraint values and modes, markers of the graphs and "
                       "the world, the run's metadata, on /qpformation/... topics in frame "
                       "map, stamped by the simulation clock. --to FILE.mcap writes one MCAP "
                       "file, any other path a rosbag2 bag folder. A compare folder's worst "
                       "runs (by max_g) go into the folder --to. Nothing is replaced without "
                       "--force.")
    e.add_argument("result", metavar="RESULT", help="a result file (result.npz, "
                   "runs/*.npz), a run folder, or a compare folder (with --worst)")
    e.add_argument("--to", required=True, metavar="PATH",
                   help="run.mcap (one file) or run_bag/ (a rosbag2 folder); for a compare "
                        "folder, the folder the worst runs go into")
    e.add_argument("--force", action="store_true", help="replace an export already there")
    e.add_argument("--worst", type=int, default=None, metavar="N",
                   help="a compare folder's N worst runs per controller (default 1)")
    e.add_argument("--format", choices=["mcap", "rosbag2"], default=None,
                   help="a compare folder's exports: MCAP files (default) or bags")
    e.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap",
                   help="a bag's storage (default mcap)")
    e.add_argument("--distro", choices=["jazzy", "humble"], default="jazzy",
                   help="the ROS 2 message definitions written (default jazzy)")
    e.add_argument("--start", type=float, default=0.0, metavar="SECONDS",
                   help="the stamp of t = 0 [s] (default 0)")
    e.set_defaults(func=_cmd_export)
    b = sub.add_parser("bench", help="time the control laws and the simulator")
    b.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000, 10000],
                   help="team sizes (default 10 100 1000 10000)")
    b.add_argument("--repeats", type=int, default=None, help="timed repeats per size")
    b.add_argument("--no-qp", action="store_true", help="only the closed-form law")
    b.add_argument("--batch", action="store_true",
                   help="time a 1,000-instance sweep one by one and batched (simulate_batch)")
    b.add_argument("--scale", action="store_true",
                   help="time the graphs of 100,000 robots, a 10,000-sweep's memory and a "
                        "1,000,000-instance compare's first run")
    b.add_argument("--crowd", action="store_true",
                   help="the sampled filter's step with every pair kept apart against ORCA's "
                        "on dense crowds of --sizes robots (ORCA needs the orca extra)")
    b.add_argument("--envs", action="store_true",
                   help="steps per second of M = 1, 64, 1024 episodes as one vector "
                        "environment and as M separate ones, shield on and off (needs the "
                        "envs extra)")
    b.set_defaults(func=_cmd_bench)
    return p


#: The path arguments of the commands (attribute: how a message names it).
_PATHS = {"target": "EXPERIMENT", "experiment": "EXPERIMENT", "out": "--out", "video": "--video",
          "folder": "DIR", "result": "RESULT", "to": "--to"}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (0, 1 for a failed run, 2 bad input, 130 Ctrl-C)."""
    logger = logging.getLogger("qpformation")
    level, handler = logger.level, None
    try:
        interrupts_as_usual()             # from here on, Ctrl-C is a KeyboardInterrupt
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.version:
            if args.command is not None:
                parser.error("--version takes no command")
            print(f"qpformation {__version__}")
            return 0
        if args.command is None:
            parser.error("the following arguments are required: COMMAND")
        for attr, shown in _PATHS.items():          # every path given: one that can exist
            if getattr(args, attr, None):              # (an empty one: the command says)
                legal_path(getattr(args, attr), shown)
        handler = _log_to_stderr(getattr(args, "quiet", False), getattr(args, "verbose", 0))
        return int(args.func(args))
    except QPFormationError as exc:
        print(f"qpformation: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("qpformation: interrupted", file=sys.stderr)
        return INTERRUPTED_STATUS
    except BrokenPipeError:                  # the reader went away (| head): not an error
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    finally:
        if handler is not None:
            logger.removeHandler(handler)
        logger.setLevel(level)


def _log_to_stderr(quiet: bool, verbose: int) -> logging.Handler:
    """Show the ``qpformation`` logger on stderr (a handler added to it).

    Errors only with -q, warnings by default, what the library does with -v, each
    run with -vv.
    """
    level = (logging.ERROR if quiet else logging.WARNING if not verbose
             else logging.INFO if verbose == 1 else logging.DEBUG)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("qpformation: %(message)s"))
    handler.setLevel(level)
    logger = logging.getLogger("qpformation")
    logger.setLevel(min(level, logger.getEffectiveLevel()))
    logger.addHandler(handler)
    return handler


if __name__ == "__main__":
    sys.exit(main())
