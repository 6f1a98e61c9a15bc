"""The ``qpformation`` command.

- ``qpformation run paper --out DIR``: the paper's §VI experiment with the closed-form
  law; prints the summary and writes Fig. 7, Fig. 6 and the mode timeline as PNGs.
- ``qpformation run EXPERIMENT.toml``: one configuration of an experiment file.
- ``qpformation compare EXPERIMENT.toml --out DIR``: every controller of an experiment.
- ``qpformation bench``: timings of the control laws and the simulator.

Bad input ends with a one-line error on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from .errors import OutputFolderError, QPFormationError

__all__ = ["main"]


def _print_table(rows: list[tuple[str, str]], title: str = "") -> None:
    if title:
        print(title)
    width = max((len(k) for k, _ in rows), default=0)
    for k, val in rows:
        print(f"  {k:<{width}}  {val}")


def _fmt(x: object) -> str:
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)


def run_paper(out: Path, controller_name: str = "closed-form") -> dict[str, object]:
    """Simulate the §VI experiment, print its summary and write its figures into ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    from . import metrics, plot, runner, scenarios
    from .controllers import make_controller
    from .sim import simulate

    scenario = scenarios.paper_line()
    controller = make_controller(controller_name)
    out.mkdir(parents=True, exist_ok=True)
    result = simulate(scenario, controller)
    runner._save_result(result, out / "paper.npz")
    s = metrics.summary(result)
    keys = ["max_distance", "max_g", "entered_unsafe", "mode_switches", "chattering_rate",
            "lead_goal_distance", "lead_time_to_goal", "final_formation_error", "path_length"]
    keys += [k for k in s if k.startswith(("time_unsafe[", "formation_error["))]
    _print_table([(k, _fmt(s[k])) for k in keys],
                 f"paper experiment (§VI), controller {controller.name}:")
    figs = {
        "fig7_y.png": plot.coordinates(result, axis="y"),
        "fig6_snapshots.png": plot.snapshots(result, times=(0.0, 12.0, 20.0, 45.0)),
        "modes.png": plot.mode_timeline(result),
        "constraints.png": plot.constraint_values(result),
    }
    for name, fig in figs.items():
        runner._save_figure(fig, out / name)
        print(f"wrote {out / name}")
    return s


def _cmd_run(args: argparse.Namespace) -> int:
    if args.target == "paper":
        out = Path(args.out or "results/run-paper")
        if out.is_dir() and any(out.iterdir()) and not (out / "paper.npz").exists():
            raise OutputFolderError(f"--out {out}: holds other files (a compare folder?); "
                                    "choose a new or empty folder")
        run_paper(out, args.controller or "closed-form")
        return 0
    from . import runner

    return runner.cli_run(args)


def _cmd_compare(args: argparse.Namespace) -> int:
    from . import runner

    return runner.cli_compare(args)


def _cmd_bench(args: argparse.Namespace) -> int:
    from . import bench

    bench.main(sizes=args.sizes, repeats=args.repeats, qp=not args.no_qp)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``qpformation`` command."""
    p = argparse.ArgumentParser(prog="qpformation", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run the paper's experiment or one experiment configuration")
    r.add_argument("target", help="'paper' or an experiment file (TOML)")
    r.add_argument("--out", help="output folder (default results/<name>)")
    r.add_argument("--controller", help="controller name (default: closed-form, or the "
                   "experiment's first)")
    r.add_argument("--instance", type=int, default=0,
                   help="scenario instance of a sweep to run (default 0)")
    r.set_defaults(func=_cmd_run)
    c = sub.add_parser("compare", help="run every controller of an experiment file")
    c.add_argument("experiment", help="experiment file (TOML)")
    c.add_argument("--out", required=True, help="output folder")
    c.add_argument("--jobs", type=int, default=None, help="worker processes (default: cores)")
    c.add_argument("--scheduler", default=None, help="address of a Dask distributed scheduler")
    how = c.add_mutually_exclusive_group()
    how.add_argument("--resume", action="store_true",
                     help="keep the runs already in --out and run the others")
    how.add_argument("--force", action="store_true",
                     help="move the results already in --out aside (to DIR.old-N) and start "
                          "over")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    c.set_defaults(func=_cmd_compare)
    b = sub.add_parser("bench", help="time the control laws and the simulator")
    b.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000, 10000],
                   help="team sizes (default 10 100 1000 10000)")
    b.add_argument("--repeats", type=int, default=None, help="timed repeats per size")
    b.add_argument("--no-qp", action="store_true", help="only the closed-form law")
    b.set_defaults(func=_cmd_bench)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except QPFormationError as exc:
        print(f"qpformation: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("qpformation: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
