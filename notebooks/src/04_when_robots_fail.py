# %% [markdown]
# # 04 — When robots fail
#
# The point of cooperative leader-following (§I, §VII): *"because the robots are
# sensitive to constraints, they stop as a team to accommodate failed robots."* This
# notebook breaks the §VI team in four ways — a robot that stops for a while, one that
# slows down, one that fails for good, and imperfect sensing (noise, latency, lost
# messages) — and shows what the closed-form switched law and the QP safety filter do,
# the filter both with the paper's condition (`safety="paper"`: $\dot g \le 0$ on active
# constraints) and with the sampled-time one (`safety="sampled"`), which is the one with
# a guarantee for the simulated, sampled robots.

# %%
import os

import qpformation as qf

# The test suite sets QPFORMATION_SHORT=1 to run every notebook on short horizons.
SHORT = os.environ.get("QPFORMATION_SHORT") == "1"
controllers = {
    "closed-form": qf.ClosedFormSwitching(gain=1.0),
    "qp-exact": qf.QPSafetyFilter(gain=1.0, backend="exact"),
    "qp-sampled": qf.QPSafetyFilter(gain=1.0, backend="exact", safety="sampled"),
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
# the edge of their 1.6 m ranges and chatter there between CRITICAL and UNSAFE; the
# paper's QP filter stops them at the 1.3 m critical boundary, because it enforces
# $\dot g \le 0$ on every active constraint; the sampled filter lets them use the whole
# range and stops them just inside 1.6 m, one doubled step from the boundary.

# %%
results = compare(qf.scenarios.paper_line())
fig = qf.plot.compare_modes(results)

# %% [markdown]
# ## A robot that slows down
#
# `R3` moves at 30 % of its commanded speed from 10 s to 30 s. The team slows to its pace
# instead of leaving it behind. Both laws switch modes a lot here: the slow robot keeps
# its leader's constraint right at a region boundary, so the leader flips between SAFE
# and CRITICAL (the paper's QP filter, which holds it at the critical radius, flips even
# more often than the closed-form law, which holds it at the unsafe one). The mode
# switches are printed with the other figures.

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
# and loses 10 % of the messages (holding the last one). On car-like robots (the paper's)
# the sampled filter is refused: its guarantee is for point robots, whose next position
# is exactly `q + dt·u`. So we run the closed-form law and the paper's filter on the cars,
# and the sampled filter on point robots, with a margin of 10 cm: what a view can be off
# by (4σ of noise per coordinate, and 0.1 s of latency at 0.2 m/s). Over a few seeds we
# count the steps with a violated constraint and the worst edge length.

# %%
sensing = qf.Sensing(noise_std=0.02, latency=0.1, loss_probability=0.1)
cars = qf.scenarios.paper_line(robot="car", sensing=sensing)
points = qf.scenarios.paper_line(sensing=sensing)
runs = {"closed-form": (cars, controllers["closed-form"]),
        "qp-exact": (cars, controllers["qp-exact"]),
        "qp-sampled+margin (points)": (
            points, qf.QPSafetyFilter(gain=1.0, safety="sampled", margin=0.1))}
seeds = range(2 if SHORT else 10)
for name, (scenario, c) in runs.items():
    worst, unsafe = 0.0, 0
    for seed in seeds:
        s = qf.metrics.summary(qf.simulate(scenario, c, seed=seed))
        worst, unsafe = max(worst, s["max_distance"]), unsafe + s["broken_steps"]
    print(f"{name:28s} worst edge {worst:.3f} m, steps with g > 0: {unsafe} over "
          f"{len(seeds)} seeds")
res = qf.simulate(cars, controllers["qp-exact"], seed=0)
fig = qf.plot.constraint_values(res)

# %% [markdown]
# **Reading.** The closed-form law relies on the UNSAFE law to come back, and so crosses
# the 1.6 m boundary by a centimetre or two, many times. The paper's filter holds this
# line inside the critical radius with perfect sensing, but it is not safe in general: on
# random trees with faults the constraint's other robot moves too and the filter's
# $\dot g \le 0$ with the neighbour held still lets edges grow past the range (the
# Monte Carlo experiment, `experiments/montecarlo.toml`, counts how often). The sampled
# filter keeps $g \le 0$ at every step with exact views, whatever robots stop, slow down
# or fail; with noise, the margin covers view errors up to its size. With noise and lost
# or late messages the two other laws have no guarantee, since each robot constrains
# what it *sees*. In these runs all stay well inside the 2 m blind distance.
