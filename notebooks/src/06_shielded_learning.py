# %% [markdown]
# # 06 — Learning with a shield
#
# A learned policy knows only what its reward tells it. Here the reward is *reach the goal
# fast*: the lead's progress to its goal, minus a small price per second. The range
# constraints that keep the team in sight of each other are not in it. We train a small
# policy on the §VI line, where `R3` stops for 10 s on the way, twice: once unshielded,
# its commands applied as they are, and once through the QP safety filter with the
# sampled condition (`shield="sampled"`), which keeps $g \le 0$ at every sample whatever
# the policy commands. The environments report each step's constraint violations as
# `info["cost"]` (the safety-gymnasium convention), beside the reward, so we can count
# every violation of every step of every episode of training.
#
# The policy is linear, one matrix shared by every robot: $u_i = W o_i + b$, with $o_i$
# robot $i$'s row of the observation (its set-point, its leader and its constraint
# neighbours, relative to itself). It is trained by the cross-entropy method, NumPy only:
# each iteration draws a population of $(W, b)$, runs one episode of each, and refits
# the sampling distribution to the best. The whole population runs as one
# `FormationVectorEnv`: one shield call and one model step per control period for every
# episode at once.

# %%
import os

import matplotlib.pyplot as plt
import numpy as np
from gymnasium.utils.env_checker import check_env

import qpformation as qf

# The test suite sets QPFORMATION_SHORT=1 to run every notebook on short horizons.
SHORT = os.environ.get("QPFORMATION_SHORT") == "1"
if SHORT:
    scenario = qf.scenarios.paper_line(goal=(0.0, 1.5), stop_start=1.0, stop_duration=4.0,
                                       duration=10.0)
    POPULATION, ELITE, ITERATIONS = 12, 3, 3
else:
    scenario = qf.scenarios.paper_line(goal=(0.0, 3.0), stop_start=2.0, stop_duration=10.0,
                                       duration=25.0)
    POPULATION, ELITE, ITERATIONS = 48, 8, 15
net = scenario.network
GOAL = np.asarray(net.goal)
TIME_PRICE = 0.1        # [1/s]: the price of a second, in metres of progress


def reach_fast(scenario, before, after):
    """The lead's progress to its goal [m] minus the price of the step."""
    progress = np.linalg.norm(before[0] - GOAL) - np.linalg.norm(after[0] - GOAL)
    return float(progress - TIME_PRICE * scenario.dt)


OPTIONS = {"reward": reach_fast, "frame": "relative", "goal_tolerance": 0.2}
print(f"{scenario.name}: {net.n} robots, goal {GOAL} m, R3 stopped "
      f"{scenario.faults[0].start:g}-{scenario.faults[0].end:g} s, {scenario.steps} steps "
      f"of {scenario.dt} s")

# %% [markdown]
# ## The environment
#
# `qf.envs.make("formation-v0", ...)` is a Gymnasium environment (also registered as
# `gymnasium.make("qpformation/Formation-v0", ...)`): the action is the team's commands,
# an `(n, 2)` box of $\pm$`max_speed` m/s; the observation one bounded row per robot.
# It passes Gymnasium's own checker.

# %%
env = qf.envs.make("formation-v0", scenario=scenario, shield="sampled", **OPTIONS)
check_env(env, skip_render_check=True)
obs, info = env.reset(seed=0)
print("action", env.action_space)
print("observation", env.observation_space.shape, "row of R1:", obs[0].round(2))
obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
print(f"reward {reward:.4f}, cost {info['cost']}, t = {info['t']:.2f} s, "
      f"terminated {terminated}, truncated {truncated}")

# %% [markdown]
# ## The policy, its episodes and the cross-entropy method
#
# `evaluate` runs one episode of each parameter vector in a vector environment of the
# population's size, and returns each episode's return, its violations (the sum of its
# steps' costs), its largest constraint value and the time its lead reached the goal
# (NaN if it did not). A sub-environment that ends is reset by the vector environment at
# the next step; its later steps are not counted.

# %%
SIZE = env.observation_space.shape[1]
DIM = 2 * SIZE + 2
V_MAX = float(env.action_space.high.max())


def commands(theta, obs):
    """The population's commands (P, n, 2) [m/s] from its parameters (P, DIM)."""
    W = theta[:, :2 * SIZE].reshape(len(theta), 2, SIZE)
    b = theta[:, 2 * SIZE:].reshape(len(theta), 1, 2)
    return np.clip(np.einsum("pnf,pcf->pnc", obs, W) + b, -V_MAX, V_MAX)


def evaluate(vec, theta):
    """One episode per row of theta: returns, violations, max g and time to goal [s]."""
    P = len(theta)
    obs, _ = vec.reset(seed=0)
    ret, cost = np.zeros(P), np.zeros(P)
    max_g = np.full(P, -np.inf)
    t_goal = np.full(P, np.nan)
    alive = np.ones(P, dtype=bool)
    while alive.any():
        obs, reward, terminated, truncated, info = vec.step(commands(theta, obs))
        ret[alive] += reward[alive]
        cost[alive] += info["cost"][alive]
        max_g[alive] = np.maximum(max_g[alive], info["constraint_values"][alive].max(axis=1))
        reached = alive & terminated
        t_goal[reached] = info["t"][reached]
        alive &= ~(terminated | truncated)
    return ret, cost, max_g, t_goal


def train(shield, seed=0):
    """The cross-entropy method; the mean policy is always one of the population."""
    vec = qf.envs.make("formation-vector-v0", num_envs=POPULATION, scenario=scenario,
                       shield=shield, **OPTIONS)
    rng = np.random.default_rng(seed)
    mean, std = np.zeros(DIM), np.full(DIM, 0.3)
    log = {k: [] for k in ("violations", "max_g", "return", "best", "time_to_goal",
                           "reached")}
    for _ in range(ITERATIONS):
        theta = mean + std * rng.standard_normal((POPULATION, DIM))
        theta[0] = mean
        ret, cost, max_g, t_goal = evaluate(vec, theta)
        elite = theta[np.argsort(ret)[-ELITE:]]
        log["violations"].append(cost.sum())
        log["max_g"].append(max_g.max())
        log["return"].append(ret[0])
        log["best"].append(ret.max())
        log["time_to_goal"].append(t_goal[0])
        log["reached"].append(np.isfinite(t_goal).mean())
        mean, std = elite.mean(axis=0), elite.std(axis=0) + 0.02
    vec.close()
    return mean, {k: np.array(v) for k, v in log.items()}


# %% [markdown]
# ## Training, unshielded and shielded
#
# The same method, the same seed, the same reward; only the shield differs.

# %%
policies, history = {}, {}
for name, shield in (("no shield", None), ("shield: sampled", "sampled")):
    policies[name], history[name] = train(shield)
    h = history[name]
    print(f"{name:16s} violations in training {int(h['violations'].sum()):6d} "
          f"(largest g {h['max_g'].max():+.2e}), last mean-policy return "
          f"{h['return'][-1]:.3f}, time to goal {h['time_to_goal'][-1]:.2f} s, "
          f"episodes reaching the goal {100 * h['reached'][-1]:.0f} %")

# %%
fig, axes = plt.subplots(1, 3, figsize=(12, 3.4), layout="constrained")
for name, h in history.items():
    it = np.arange(1, len(h["return"]) + 1)
    axes[0].plot(it, h["violations"], marker="o", label=name)
    axes[1].plot(it, h["return"], marker="o", label=f"{name}: mean policy")
    axes[1].plot(it, h["best"], ls=":", label=f"{name}: best of population")
    axes[2].plot(it, h["time_to_goal"], marker="o", label=name)
axes[0].set_yscale("symlog")
axes[0].set_title("violations per iteration (all episodes, all steps)", fontsize=9)
axes[1].set_title("return [m]", fontsize=9)
axes[2].set_title("time to goal of the mean policy [s]", fontsize=9)
for ax in axes:
    ax.set_xlabel("iteration")
    ax.legend(fontsize="x-small")

# %% [markdown]
# Unshielded, every iteration breaks constraints by the thousands (samples × edges with
# $g > 0$, summed over the population) and the method does not care: the best policies
# send the lead to the goal at full speed while `R3` stands still, and `R2` follows the
# lead out of `R3`'s range. Shielded, there is not one violation in any step of any
# episode of training (the largest $g$ ever seen is negative), from the first, random
# policies on. Both learn to reach the goal; the shielded team gets there later, since
# the filter holds the lead within range of `R2` and `R2` of `R3` until `R3` moves again.
# On the full run: 0 violations against about 2.2 × 10⁵ in training, and the mean policy
# reaches the goal in 18.45 s shielded against 14.05 s unshielded.
#
# ## The trained policies, step by step
#
# Each trained policy drives one episode of the Gymnasium environment, shielded as it was
# trained and the other way round; `render()` draws the team (red: a violated constraint).

# %%
def episode(theta, shield, at=None):
    """One episode of the policy: its result, return, violations and a frame at `at` [s]."""
    env = qf.envs.make("formation-v0", scenario=scenario, shield=shield,
                       render_mode="rgb_array", **OPTIONS)
    obs, info = env.reset(seed=0)
    total, cost, frame, done = 0.0, 0.0, None, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(commands(theta[None], obs[None])[0])
        total += reward
        cost += info["cost"]
        if at is not None and frame is None and info["t"] >= at:
            frame = env.render()
        done = terminated or truncated
    result = env.result()
    env.close()
    return result, total, cost, (info["t"] if terminated else np.nan), frame


AT = 0.5 * (scenario.faults[0].start + scenario.faults[0].end)
runs = {}
for name, theta in policies.items():
    for shield in (None, "sampled"):
        runs[(name, shield)] = episode(theta, shield, at=AT)
        _, total, cost, t_goal, _ = runs[(name, shield)]
        print(f"trained with {name:16s} run {'shielded' if shield else 'unshielded':10s} "
              f"return {total:.3f}, violations {int(cost):4d}, time to goal {t_goal:.2f} s")

# %%
SHOWN = {"trained and run unshielded": runs[("no shield", None)],
         "trained and run shielded": runs[("shield: sampled", "sampled")]}
fig, axes = plt.subplots(1, 2, figsize=(8, 4.2), layout="constrained")
for ax, (title, run) in zip(axes, SHOWN.items()):
    ax.imshow(run[4])
    ax.set_axis_off()
    ax.set_title(f"{title}, t = {AT:g} s", fontsize=9)

# %%
fig = qf.plot.compare_constraints({title: run[0] for title, run in SHOWN.items()})

# %% [markdown]
# The shield is what keeps the constraints, not what the policy learned: the policy
# trained unshielded is safe when run through the shield, and the one trained shielded
# breaks the constraints as soon as the shield is taken away. The sampled guarantee holds
# for any nominal command, a random one in the first iteration as much as a trained one.
#
# ## In your own learner
#
# - `gymnasium.make("qpformation/Formation-v0", scenario=..., shield="sampled")` (after
#   `import qpformation.envs`) for one episode at a time;
#   `gymnasium.make_vec("qpformation/Formation-v0", num_envs=M, ...)` gives the
#   vectorised `FormationVectorEnv`, stepping every episode at once (`qpformation bench
#   --envs` measures it against `M` separate environments).
# - `info["cost"]` is the per-step cost for constrained methods (Lagrangian PPO, CPO);
#   `env.result()` is the episode as a `SimResult` for `qf.plot` and `qf.metrics`.
# - `qpformation.envs.parallel_env(scenario, shield="sampled")` is the same team as a
#   PettingZoo `ParallelEnv`, one agent per robot, each with its own cost.
#
# The spaces, the reward, the cost and the seeding are described in `docs/envs.md`.
