"""The navigation function's gradient against a compiled loop of the same formula.

    python tools/nf_kernel.py          # needs numba (pip install numba); else NumPy only
    git show 1e2b712:qpformation/world.py > /tmp/world_old.py
    python tools/nf_kernel.py /tmp/world_old.py    # an older world.py timed beside it

Times, in one run, at the 1,000 free points of ``qpformation.bench.navigation_rows``
(a 10 m world with 10 disk obstacles, ``bench.bench_world``): the quadratic gradient
``q − q_goal`` (``potentials.lead_gradient``), ``NavigationFunction.gradient`` (NumPy),
and, if numba is installed, one compiled pass over points and obstacles of the same
formula (ref. [9]; ``world.py`` gives it), and the ``NavigationFunction`` of another
``world.py`` given as the argument (an earlier version of the module). Prints the
median of 5 rounds per variant and its ratio to the quadratic gradient; checks that the
kernel and the other version agree to 1e-9.
"""

from __future__ import annotations

import importlib.util
import statistics
import sys
import timeit
from collections.abc import Callable
from typing import Any

import numpy as np

from qpformation.bench.laws import bench_world
from qpformation.model.potentials import lead_gradient


def _kernel() -> Any:
    import numba

    @numba.njit(fastmath=True)
    def kern(q: Any, coef: Any, sig: Any, cen: Any, origin: Any, goal: Any,
             inv_r02: float, k: float, out: Any) -> None:
        for j in range(q.shape[0]):
            px = q[j, 0] - origin[0]
            py = q[j, 1] - origin[1]
            pp = px * px + py * py
            beta, s0, s1x, s1y = 1.0, 0.0, 0.0, 0.0
            for i in range(coef.shape[0]):                      # β_i, β, Σσ_i/β_i, ...
                bi = coef[i, 0] * px + coef[i, 1] * py + coef[i, 2] * pp + coef[i, 3]
                beta *= bi
                r = sig[i] / bi
                s0 += r
                s1x += r * cen[i, 0]
                s1y += r * cen[i, 1]
            ex = q[j, 0] - goal[0]
            ey = q[j, 1] - goal[1]
            gm = (ex * ex + ey * ey) * inv_r02
            bp = beta if beta > 0.0 else 0.0
            f = 2.0 * inv_r02 * (gm ** k + bp) ** (-1.0 - 1.0 / k)
            a = f * bp
            c = f * gm / k * beta
            out[j, 0] = a * ex - c * (px * s0 - s1x)
            out[j, 1] = a * ey - c * (py * s0 - s1y)

    return kern, numba.__version__


def main() -> None:
    nf = bench_world()
    rng = np.random.default_rng(1)
    q = rng.uniform(-10.0, 10.0, size=(4000, 2))
    q = q[nf.world.is_free(q)][:1000]
    goal = np.asarray(nf.goal)
    fns: dict[str, Callable[[], Any]] = {
        "quadratic": lambda: lead_gradient(q, goal),
        "navigation function (NumPy)": lambda: nf.gradient(q)}
    try:
        kern, version = _kernel()
    except ImportError:
        print("numba is not installed: NumPy only")
    else:
        out = np.empty((len(q), 2))
        args = (q, np.ascontiguousarray(nf._coef), np.ascontiguousarray(nf._grad[0]),
                np.ascontiguousarray(nf._grad[1:].T), nf._origin, nf._goal,
                nf._inv_r02, nf.kappa, out)
        kern(*args)
        err = np.max(np.abs(out - nf.gradient(q))) / np.max(np.abs(out))
        if not err < 1e-9:
            raise SystemExit(f"the kernel disagrees with NavigationFunction.gradient: {err:.3g}")
        fns[f"navigation function (numba {version})"] = lambda: kern(*args)
    if len(sys.argv) > 1:
        spec = importlib.util.spec_from_file_location("qpformation._world_other", sys.argv[1])
        if spec is None or spec.loader is None:
            raise SystemExit(f"cannot load {sys.argv[1]}")
        other = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = other                  # its relative imports need a package
        spec.loader.exec_module(other)
        w = nf.world
        onf = other.NavigationFunction(other.SphereWorld(
            bounds=w.bounds, obstacles=[(tuple(c), float(r)) for c, r in
                                        zip(w.centers[1:], w.radii[1:])], name=w.name),
            tuple(nf.goal), nf.kappa)
        err = np.max(np.abs(onf.gradient(q) - nf.gradient(q))) / np.max(np.abs(nf.gradient(q)))
        if not err < 1e-9:
            raise SystemExit(f"{sys.argv[1]} disagrees with NavigationFunction.gradient: {err:.3g}")
        fns[f"navigation function ({sys.argv[1]})"] = lambda: onf.gradient(q)
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(5):
        for k, f in fns.items():
            times[k].append(min(timeit.repeat(f, number=500, repeat=5)) / 500 * 1e6)
    tq = statistics.median(times["quadratic"])
    for k, t in times.items():
        m = statistics.median(t)
        print(f"{k:34s} {m:7.1f} µs per 1,000 points   ratio {m / tq:5.2f}")


if __name__ == "__main__":
    main()
