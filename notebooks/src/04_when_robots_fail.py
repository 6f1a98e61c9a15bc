# %% [markdown]
# # 04 — When robots fail
#
# The point of cooperative leader-following (§I, §VII): *"because the robots are
# sensitive to constraints, they stop as a team to accommodate failed robots."* This
# notebook breaks the §VI team in four ways — a robot that stops for a while, one that
# slows down, one that fails for good, and imperfect sensing (noise, latency, lost
# messages) — and shows what the closed-form switched law and the QP safety filter do.

# %%
import os

import qpformation as qf

# The test suite sets QPFORMATION_SHORT=1 to run every notebook on short horizons.
SHORT = os.environ.get("QPFORMATION_SHORT") == "1"
controllers = {
    "closed-form": qf.ClosedFormSwitching(gain=1.0),
    "qp-exact": qf.QPSafetyFilter(gain=1.0, backend="exact"),
}


def compare(scenario, seed=0):
    """Run both controllers; draw y(t) side by side; print the headline figures."""
    results = {name: qf.simulate(scenario, c, seed=seed) for name, c in controllers.items()}
    qf.plot.compare_coordinates(results, axis="y")
    for name, res in results.items():
        s = qf.metrics.summary(res)
        print(f"{name:12s} max edge {s['max_distance']:.3f} m, unsafe steps "
              f"{s['unsafe_steps']:4d}, switches {s['mode_switches']:4d}, lead to goal "
              f"{100 * s['lead_goal_distance']:.2f} cm, formation error "
              f"{100 * s['final_formation_error']:.2f} cm")
    return results

# %% [markdown]
# ## A robot that stops (the paper's experiment)
#
# `R3` stands still from 15 s to 22 s. The closed-form law lets `R2` and `R1` drift to
# the edge of their 1.6 m ranges and chatter there between CRITICAL and UNSAFE; the QP
# filter stops them at the 1.3 m critical boundary, because it enforces $\dot g \le 0$ on
# every active constraint.

# %%
results = compare(qf.scenarios.paper_line())
fig = qf.plot.compare_modes(results)

# %% [markdown]
# ## A robot that slows down
#
# `R3` moves at 30 % of its commanded speed from 10 s to 30 s. The team slows to its pace
# instead of leaving it behind. Both laws switch modes a lot here: the slow robot keeps
# its leader's constraint right at a region boundary, so the leader flips between SAFE
# and CRITICAL (the QP filter, which holds it at the critical radius, flips even more
# often than the closed-form law, which holds it at the unsafe one). The mode switches
# are printed with the other figures.

# %%
slow = qf.scenarios.paper_line(faults=[qf.Slow("R3", factor=0.3, start=10.0, duration=20.0)],
                               duration=40.0 if SHORT else 60.0)
results = compare(slow)

# %% [markdown]
# ## A robot that fails for good
#
# `R3` fails at 15 s: it stops and stops talking (its neighbours hold its last message).
# The team must wait for it, not break up: no constraint edge may grow past the 2 m blind
# distance, however long we wait. The lead never reaches its goal — that is the point.

# %%
failed = qf.scenarios.paper_line(faults=[qf.Fail("R3", at=15.0)],
                                 duration=30.0 if SHORT else 60.0)
results = compare(failed)
fig = qf.plot.snapshots(results["closed-form"], times=(15.0, failed.duration))

# %% [markdown]
# ## Sensing noise, latency and packet loss
#
# The paper's robots see each other through omnidirectional cameras and talk over
# 802.11b. Here each robot sees its neighbours with 2 cm of Gaussian noise, 100 ms late,
# and loses 10 % of the messages (holding the last one), on car-like robots. Over a few
# seeds we count the steps with a violated constraint and the worst edge length.

# %%
noisy = qf.scenarios.paper_line(
    robot="car", sensing=qf.Sensing(noise_std=0.02, latency=0.1, loss_probability=0.1))
seeds = range(2 if SHORT else 10)
rows = []
for name, c in controllers.items():
    for seed in seeds:
        s = qf.metrics.summary(qf.simulate(noisy, c, seed=seed))
        rows.append((name, seed, s["max_distance"], s["unsafe_steps"]))
for name in controllers:
    mine = [r for r in rows if r[0] == name]
    print(f"{name:12s} worst edge {max(r[2] for r in mine):.3f} m, "
          f"unsafe steps {sum(r[3] for r in mine)} over {len(mine)} seeds")
res = qf.simulate(noisy, controllers["qp-exact"], seed=0)
fig = qf.plot.constraint_values(res)

# %% [markdown]
# **Reading.** With perfect sensing the QP filter never lets a constraint reach its
# unsafe region; the closed-form law relies on the UNSAFE law to come back, and so
# crosses the 1.6 m boundary by a centimetre or two, many times. With noise and lost or
# late messages neither law has a guarantee any more, since each robot constrains what it
# *sees*: the filter's edges now grow past the 1.3 m critical radius, and the closed-form
# law's past 1.6 m more often. In these runs both stay well inside the 2 m blind distance.
