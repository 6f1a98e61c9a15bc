# %% [markdown]
# # 02 — The closed-form law against the QP safety filter
#
# The paper's CRITICAL law (eq. 5) bends a robot's potential-field command by $\alpha\nabla g$
# with $\alpha$ bounded by eq. 6 so that $\phi$ still decreases. The same idea, cast as an
# optimisation (`docs/design.md`, *The QP filter with the paper's condition*): every
# robot solves
#
# $$\min_u \tfrac12\|u - u_{nom}\|^2 \quad\text{s.t.}\quad
# \nabla g_c\cdot u \le 0 \text{ (active } c), \quad \nabla\phi\cdot u \le 0,$$
#
# with $u_{nom} = -k\nabla\phi$ the SAFE law (eq. 3) and the speed limit left to the robot
# model, which scales a command down by its norm (so it keeps its direction). With no
# active constraint the answer is the SAFE law; with one active constraint it is
# $u^* = u_{nom} - \lambda\nabla g$, i.e. eq. 5 with $\alpha^* = \lambda/k$, the *smallest*
# $\alpha$ that keeps $\dot g \le 0$: the closed-form law with `alpha="minimal"`, its exact
# twin. That is the filter's `safety="paper"`. Its second condition, `safety="sampled"`,
# is the one that is safe for the sampled robots the simulator runs; the last section
# shows why it is needed.

# %%
import os

import numpy as np
import pandas as pd

import qpformation as qf

# The test suite sets QPFORMATION_SHORT=1 to run every notebook on short horizons.
SHORT = os.environ.get("QPFORMATION_SHORT") == "1"
print("installed QP backends:", qf.qp.available_backends())

# %% [markdown]
# ## The same experiment under every controller
#
# Controllers are named as in experiment files; `qp-cvxpy` re-solves a parametrised
# cvxpy problem (about a millisecond per solve), the others are much faster.

# %%
names = ["closed-form", "qp-exact", "qp-osqp", "qp-qpsolvers:daqp", "qp-cvxpy"]
installed = qf.qp.available_backends()
names = [n for n in names if n == "closed-form" or n.split(":")[0][3:] in installed]
scenario = qf.scenarios.paper_line(duration=25.0 if SHORT else 45.0)
results = {name: qf.simulate(scenario, qf.controllers.make_controller(name)) for name in names}
results["qp-exact sampled"] = qf.simulate(scenario, qf.QPSafetyFilter(safety="sampled"))
table = pd.DataFrame({name: qf.metrics.summary(res) for name, res in results.items()}).T
table[["max_distance", "max_g", "unsafe_steps", "mode_switches", "chattering_rate",
       "lead_goal_distance", "final_formation_error", "control_time_median"]]

# %% [markdown]
# Every QP backend gives the same trajectory (they solve the same problems to 1e-6 or
# better); the closed-form law differs where a constraint is active, and so does the
# sampled filter, which lets the robots use the whole range.

# %%
ref = results["qp-exact"].positions
for name, res in results.items():
    print(f"{name:18s} largest distance to the qp-exact trajectory: "
          f"{np.abs(res.positions - ref).max():.2e} m")
pair = {name: results[name] for name in ("closed-form", "qp-exact")}
fig = qf.plot.compare_coordinates(pair, axis="y")

# %% [markdown]
# ## Constraint margins and modes
#
# The closed-form law lets the constrained robots reach the 1.6 m boundary while `R3` is
# stopped and chatter across it (UNSAFE ↔ CRITICAL); on this line the paper's filter
# holds them at the 1.3 m critical radius, where $\dot g \le 0$ starts to be enforced.
# That is this line's geometry, not a guarantee: see the last section.

# %%
fig = qf.plot.compare_constraints(pair)
fig = qf.plot.compare_modes(pair)

# %% [markdown]
# ## The equivalence, step by step
#
# **SAFE steps are identical.** On the closed-form run's own positions, the two
# controllers give the same command to every SAFE robot.
#
# **The twin.** With at most one active constraint per robot the paper's filter *is*
# `ClosedFormSwitching(alpha="minimal")`: the two runs of the §VI experiment coincide.
#
# **α\* against the eq. 6 bound.** For CRITICAL robots the filter reports
# $\alpha^* = \lambda/k$ from its dual; eq. 6 requires
# $\alpha < \|\nabla\phi\|^2 / |\nabla\phi\cdot\nabla g|$ when $\nabla\phi\cdot\nabla g < 0$.
# On the paper's straight line, $\nabla\phi$ and $\nabla g$ are antiparallel while `R3` is
# stopped, and the filter's optimum is $u^* = 0$: the robot waits, $\alpha^*$ sits *on* the
# bound ($\dot\phi = 0$, the boundary of eq. 6's strict inequality) and can exceed the
# paper's $\alpha \le 1$. The default closed-form law's $\alpha$ is at most $\beta$ times
# the bound and at most 1.

# %%
cf_run = results["closed-form"]
closed = qf.ClosedFormSwitching(gain=1.0)
qp = qf.QPSafetyFilter(gain=1.0, backend="exact")
worst_safe = 0.0
for k in range(0, len(cf_run.t), 5):
    a = qf.controllers.control_step(scenario, closed, cf_run.positions[k], t=cf_run.t[k])
    b = qf.controllers.control_step(scenario, qp, cf_run.positions[k], t=cf_run.t[k])
    safe = a.modes == qf.Mode.SAFE
    worst_safe = max(worst_safe, float(np.abs(a.u[safe] - b.u[safe]).max(initial=0.0)))
print(f"largest SAFE-step difference between the two laws: {worst_safe:.1e} m/s")

twin = qf.simulate(scenario, qf.ClosedFormSwitching(gain=1.0, alpha="minimal"))
qp_run = results["qp-exact"]
print(f"paper filter against its closed-form twin: largest position difference "
      f"{np.abs(twin.positions - qp_run.positions).max():.1e} m")
bounds = qf.metrics.alpha_bounds(qp_run, scenario)
critical = qp_run.modes == qf.Mode.CRITICAL
print("alpha* at most its eq. 6 bound at every CRITICAL step:",
      bool((qp_run.alpha[critical] <= bounds[critical] + 1e-12).all()),
      f"({int(critical.sum())} robot-steps); largest alpha* {np.nanmax(qp_run.alpha):.3f}")
fig = qf.plot.alpha_bound(qp_run, scenario)
fig = qf.plot.alpha_bound(cf_run, scenario)

# %% [markdown]
# ## Off the paper's line: random trees with faults
#
# The paper's $\dot g \le 0$ is a continuous-time condition with the neighbour held still.
# In a tree the constraint's other robot moves too (it is busy with its own
# constraints), and the simulator moves each robot a whole step $dt$ at once. On random
# faulted trees that breaks range constraints. The sampled filter shares each constraint
# between its two robots and keeps $g(q_i + 2\,dt\,u_i, q_j) \le (1-\gamma) g$ for each:
# by convexity the joint step then keeps $g \le 0$ (the proof is in the filter's docstring
# and in `docs/design.md`). A few random trees (`experiments/montecarlo.toml` runs
# 2,000 of them):

# %%
contenders = {"closed-form": qf.ClosedFormSwitching(),
              "qp-exact (paper)": qf.QPSafetyFilter(),
              "qp-exact (sampled)": qf.QPSafetyFilter(safety="sampled")}
rows = []
for i in range(4 if SHORT else 30):
    tree = qf.scenarios.random_faulted_tree(6 + i % 10, seed=100 + i, goal_distance=8.0,
                                            duration=30.0 if SHORT else 60.0, jitter=0.05)
    for name, c in contenders.items():
        s = qf.metrics.summary(qf.simulate(tree, c))
        rows.append({"controller": name, "broken": s["broken_steps"] > 0,
                     "worst edge / radius": s["max_distance_ratio"],
                     "lead time to goal [s]": s["lead_time_to_goal"]})
frame = pd.DataFrame(rows)
frame.groupby("controller").agg({"broken": "sum", "worst edge / radius": "max",
                                 "lead time to goal [s]": "mean"})

# %% [markdown]
# ## What each backend costs
#
# From the benchmark (`qpformation bench` runs the full table): time per robot of a team
# step and the raw solver's time for the same problems, measured in the same run.

# %%
from qpformation.bench import qp as benchmarks

rows = benchmarks.bench_rows(sizes=(10, 100), loop_sizes=(10,),
                             repeats=2 if SHORT else 5, min_time=0.005 if SHORT else 0.02)
pd.DataFrame(rows)
