# %% [markdown]
# # 01 — The paper's experiment, from scratch
#
# Pereira, Das, Kumar and Campos (IROS 2003), §VI: three car-like robots in a line keep
# each other in sight with omnidirectional cameras. `R1` leads and drives to a goal;
# `R2` follows `R1` and `R3` follows `R2` (the formation control graph $G_f$, Fig. 5a).
# Each robot must keep its *follower* within 1.6 m (the constraint graph $G_c$,
# Fig. 5b: the constraint edge goes from the follower, its source, to the leader, its
# target), with a critical region starting at 1.3 m. The robots are blind beyond 2 m.
#
# In the experiment `R3` is stopped by hand for about 7 s at $t \approx 15$ s. The
# paper reports that *"all the robots switch to their UNSAFE modes"* and wait, and that
# when `R3` moves again they switch back to CRITICAL and SAFE and complete the task
# (Figs. 6 and 7). This notebook builds that scenario by hand with the public API,
# runs the closed-form switched law of §V, and checks what the paper says.

# %%
import os

import numpy as np

import qpformation as qf

# The test suite sets QPFORMATION_SHORT=1 to run every notebook on short horizons.
SHORT = os.environ.get("QPFORMATION_SHORT") == "1"


# %% [markdown]
# ## The two graphs (Fig. 5)
#
# Offsets are *desired follower position minus leader position*, in the world frame.
# A `RangeConstraint(source, target, ...)` is kept by its **target**.

# %%
formation = qf.FormationGraph(
    lead="R1", goal=(0.0, 6.0),
    edges=[("R1", "R2", (0.0, -1.0)), ("R2", "R3", (0.0, -1.0))],
)
constraints = qf.ConstraintGraph([
    qf.RangeConstraint("R2", "R1", radius=1.6, critical_radius=1.3),  # R1 keeps R2 in sight
    qf.RangeConstraint("R3", "R2", radius=1.6, critical_radius=1.3),  # R2 keeps R3 in sight
])
fig = qf.plot.graphs(formation, constraints)

# %% [markdown]
# ## The scenario
#
# The robots start at their set-points ($y = 0, -1, -2$ m), move at most 0.2 m/s, and
# are controlled every 50 ms. `R3` is stopped from 15 s to 22 s. Condition (1) of the
# paper — the set-points keep every constraint — is checked when the `Scenario` is made.

# %%
scenario = qf.Scenario(
    formation=formation, constraints=constraints,
    initial={"R1": (0.0, 0.0), "R2": (0.0, -1.0), "R3": (0.0, -2.0)},
    robot=qf.SingleIntegrator(max_speed=0.2),
    faults=[qf.Stop("R3", start=15.0, duration=7.0)],
    duration=45.0, dt=0.05,
)
# the same scenario, from the library's catalogue:
assert scenario.to_dict()["formation"] == qf.scenarios.paper_line().to_dict()["formation"]
controller = qf.ClosedFormSwitching(gain=1.0)
result = qf.simulate(scenario, controller)
summary = qf.metrics.summary(result)
{k: round(v, 4) for k, v in summary.items() if "[" not in k}

# %% [markdown]
# ## Fig. 6 — snapshots
#
# Robots are coloured by mode (green SAFE, orange CRITICAL, red UNSAFE); dashed circles
# are the 1.6 m sensing ranges of the robots that keep a constraint; the star is the goal.

# %%
fig = qf.plot.snapshots(result, times=(0.0, 14.0, 20.0, 45.0))

# %% [markdown]
# ## Fig. 7 — the y coordinates, R3's stop shaded

# %%
fig = qf.plot.coordinates(result, axis="y")

# %% [markdown]
# ## Modes over time, and the constraint values

# %%
fig = qf.plot.mode_timeline(result)
fig = qf.plot.constraint_values(result)

# %% [markdown]
# ## What we see, against what the paper reports
#
# The numbers below are computed from this run.

# %%
t = result.t
k21, k22 = np.searchsorted(t, 21.0), np.searchsorted(t, 22.0)
moved = np.linalg.norm(result.positions[k22] - result.positions[k21], axis=1)
path = np.linalg.norm(np.diff(result.positions[k21:k22 + 1], axis=0), axis=2).sum(axis=0)
stop = (t >= 15.0) & (t < 22.0)
for i, r in enumerate(result.robots):
    unsafe_during_stop = (result.modes[stop, i] == qf.Mode.UNSAFE).any()
    print(f"{r}: UNSAFE while R3 stopped: {unsafe_during_stop};"
          f" moved {100 * moved[i]:.1f} cm (path {100 * path[i]:.1f} cm)"
          " in the last second of the stop")
print(f"largest constraint-edge distance: {summary['max_distance']:.3f} m (blind beyond 2 m)")
print(f"lead's distance to its goal at the end: {100 * summary['lead_goal_distance']:.3f} cm")
print(f"largest final formation error: {100 * summary['final_formation_error']:.3f} cm")

# %% [markdown]
# **Reading.** As in the paper, `R1` and `R2` stop following their potentials and
# wait for `R3`: they enter UNSAFE while `R3` stands still, and their displacement over
# the last second of the stop is a couple of centimetres at most. The waiting is not a
# standstill, though: they chatter between CRITICAL and UNSAFE at the edge of the 1.6 m
# circle (eq. 5 pushes them out, eq. 4 pulls them back), so the *path* they travel in
# that second is much longer than their displacement — the paper's remark that "this
# situation causes all interconnected robots to continuously switch between the UNSAFE
# and CRITICAL modes forcing the group to stop". `R3` itself never leaves SAFE: it has no
# constraint to keep. The constraint edges never grow much past 1.6 m, far from the 2 m
# blind distance, and once `R3` resumes the lead reaches its goal and the team its
# formation. The QP filter of notebook 02 waits without chattering.
