# %% [markdown]
# # 05 — Shielding a policy
#
# The QP safety filter takes a nominal command and returns the closest one that keeps the
# constraints. Here the nominal is not the paper's SAFE law but a *policy* of our own —
# the stand-in for a learned one, a planner or a joystick — that drives the team one step
# at a time through `qf.FormationEnv`. The policy knows nothing of the constraints: every
# robot heads for its set-point at full speed (the lead: for its goal), with a random
# push. We run it on the §VI line, where `R3` stops for a while, three times: unshielded
# (`FormationEnv(scenario)`, its commands applied as they are), shielded by the filter
# with the paper's condition and with the sampled one, and count the violations, the
# samples × constraint edges with $g > 0$.

# %%
import os

import numpy as np

import qpformation as qf

# The test suite sets QPFORMATION_SHORT=1 to run every notebook on short horizons.
SHORT = os.environ.get("QPFORMATION_SHORT") == "1"
scenario = (qf.scenarios.paper_line(stop_start=5.0, duration=20.0) if SHORT
            else qf.scenarios.paper_line())
net = scenario.network
print(f"{scenario.name}: {net.n} robots, {net.m} constraints, {scenario.steps} steps of "
      f"{scenario.dt} s; R3 stopped {scenario.faults[0].start:g}-{scenario.faults[0].end:g} s")

# %% [markdown]
# ## The policy
#
# It sees what the controllers see, the robots' `Views`: each robot's own position and its
# view of its leader. Its command is the direction to the set-point at the speed limit
# (slowing within 20 cm), plus Gaussian noise of 5 cm/s per axis.

# %%
def policy(views, rng):
    """Head for the set-point at full speed, plus noise: commands (n, 2) [m/s]."""
    target = views.leader + net.offset
    target[net.is_lead] = net.goal
    d = target - views.own
    dist = np.linalg.norm(d, axis=1, keepdims=True)
    u = net.max_speed * d / np.maximum(dist, 0.2)
    return u + rng.normal(0.0, 0.05, u.shape)


def drive(controller, seed=0):
    """Step the team with the policy to the end; the run's SimResult."""
    env = qf.FormationEnv(scenario, controller)
    rng = np.random.default_rng(seed)
    views = env.reset()
    while not env.done:
        views, info = env.step(policy(views, rng))
    return env.result()

# %% [markdown]
# ## With and without the shield
#
# The same policy, the same random pushes (seed 0), three ways.

# %%
shields = {
    "no shield": None,
    "shield: paper": qf.QPSafetyFilter(safety="paper"),
    "shield: sampled": qf.QPSafetyFilter(safety="sampled"),
}
results = {name: drive(controller) for name, controller in shields.items()}
for name, res in results.items():
    s = qf.metrics.summary(res)
    violations = int((res.constraint_values > 0).sum())
    print(f"{name:16s} violations {violations:4d} (samples x edges with g > 0), "
          f"max edge {s['max_distance']:.3f} m, lead to goal "
          f"{100 * s['lead_goal_distance']:.1f} cm")

# %% [markdown]
# Unshielded, the lead and `R2` run on while `R3` stands still and the range constraints
# break: edges stretch to about 2.5 m, beyond the 1.6 m range (on the full 45 s run, 453
# violations). Shielded, there are none: the paper's condition holds the robots at the
# 1.3 m critical radius, the sampled one lets them use the whole range (up to 1.6 m) and
# keeps $g \le 0$ at every sample whatever the policy commands — its guarantee holds for
# any nominal. On the full run all three teams end with the lead 1.5 cm from its goal:
# here the shield costs no progress, it only makes the team wait for `R3`.

# %%
fig = qf.plot.compare_coordinates(results, axis="y")

# %%
fig = qf.plot.compare_constraints(results)

# %% [markdown]
# ## The same with your own policy or a learning library
#
# `env.step(commands)` takes an `(n, 2)` array or a dict by robot name; `env.step()`
# (no commands) runs the controller's own law, and stepped so to the end `env.result()`
# is `qf.simulate(scenario, controller)`. For multi-agent learning,
# `qpformation.envs.parallel_env(scenario, shield="sampled")` is the same team as a
# PettingZoo `ParallelEnv` (one agent per robot; `pip install "qpformation[envs]"`).
