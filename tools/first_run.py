"""Seconds from starting ``qpformation compare`` on a large sweep to its first run file.

    PYTHONPATH=. python tools/first_run.py [INSTANCES] [-- COMPARE OPTIONS]
    PYTHONPATH=. python tools/first_run.py 1000000 -- --jobs 1

Writes a sweep of ``INSTANCES`` (default 1,000,000) ``random_tree`` teams of 4–8 robots
(1 s at 10 Hz, closed-form law) to a temporary folder, starts ``python -m qpformation
compare`` on it, waits for the first file in ``OUT/runs``, prints the time, and stops
the command with Ctrl-C (its runs so far are kept, then the folder is removed).
"""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SWEEP = """
[experiment]
name = "first-run"
seed = 1

[scenario]
builtin = "random_tree"
duration = 1.0
dt = 0.1
goal_distance = 1.0

[sweep]
instances = {instances}
robots = [4, 8]

[[controllers]]
name = "closed-form"
"""


def main(instances: int, options: list[str]) -> float:
    """Start the compare, return the seconds to its first run file."""
    folder = Path(tempfile.mkdtemp(prefix="qpformation-first-run-"))
    try:
        exp = folder / "sweep.toml"
        exp.write_text(SWEEP.format(instances=instances))
        out = folder / "out"
        t0 = time.monotonic()
        proc = subprocess.Popen([sys.executable, "-m", "qpformation", "compare", str(exp),
                                 "--out", str(out), "--no-progress", *options],
                                stderr=subprocess.PIPE)
        while not ((out / "runs").is_dir() and any((out / "runs").glob("*.json"))):
            if proc.poll() is not None:
                _, err = proc.communicate()
                sys.exit(f"compare ended first: {err.decode()}")
            time.sleep(0.005)
        took = time.monotonic() - t0
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=120)
        return took
    finally:
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    args = sys.argv[1:]
    cut = args.index("--") if "--" in args else len(args)
    n = int(args[0]) if cut > 0 else 1_000_000
    print(f"{n:,} instances: first run file after {main(n, args[cut + 1:]):.2f} s")
