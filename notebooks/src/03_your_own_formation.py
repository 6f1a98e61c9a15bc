# %% [markdown]
# # 03 — Your own formation
#
# How to design a formation: the two graphs of Fig. 1, a formation of your own, a
# constraint you write yourself, set-points that break condition (1), and robots that
# are not points.

# %%
import os
import warnings

import numpy as np

import qpformation as qf

# The test suite sets QPFORMATION_SHORT=1 to run every notebook on short horizons.
SHORT = os.environ.get("QPFORMATION_SHORT") == "1"

# %% [markdown]
# ## The five robots of Fig. 1
#
# `R3` leads; `R1` follows `R3`; `R2` and `R4` follow `R1`; `R5` is a terminal follower
# (we read its leader as `R3`). In $G_c$, `R3` keeps `R1` and `R5`, `R2` and `R4` keep
# each other, and `R5` keeps `R4`. With `R2`–`R4` active and `R5` violating its
# constraint from `R4` we get a formation graph $H$ like Fig. 3's: `R5` loses its control
# edge (it is UNSAFE), dotted edges are the active constraints.

# %%
fig1 = qf.scenarios.paper_fig1(duration=20.0 if SHORT else 60.0)
g = np.array([-1.0, -1.0, -0.3, -0.3, 0.05])   # constraint order of fig1.constraints
fig = qf.plot.graphs(fig1.formation, fig1.constraints, g=g)
H = qf.model.formation_graph_h(fig1.formation, fig1.constraints, g)
sorted(H.edges(data="kind"))

# %%
result = qf.simulate(fig1, qf.ClosedFormSwitching(gain=1.0))
fig = qf.plot.snapshots(result, times=(0.0, result.t[-1] / 2, result.t[-1]))
s = qf.metrics.summary(result)
print(f"max distance {s['max_distance']:.3f} m, lead {100 * s['lead_goal_distance']:.2f} cm "
      f"from its goal, worst formation error {100 * s['final_formation_error']:.2f} cm")

# %% [markdown]
# ## A formation of your own
#
# A diamond of four robots: `A` leads, `B` and `C` follow `A` on either side, `D` follows
# `B`. Every leader keeps its followers in range, and `B` and `C` keep each other. `D`
# is stopped for 6 s.

# %%
mine = qf.FormationGraph(lead="A", goal=(5.0, 5.0), edges=[
    ("A", "B", (-0.7, -0.7)), ("A", "C", (0.7, -0.7)), ("B", "D", (0.7, -0.7))])
keep = [("B", "A"), ("C", "A"), ("D", "B"), ("C", "B"), ("B", "C")]
mine_constraints = qf.ConstraintGraph(
    [qf.RangeConstraint(src, tgt, radius=1.8, critical_radius=1.5) for src, tgt in keep])
start = {r: tuple(p) for r, p in mine.setpoints((0.0, 0.0)).items()}
diamond = qf.Scenario(formation=mine, constraints=mine_constraints, initial=start,
                      faults=[qf.Stop("D", start=5.0, duration=6.0)],
                      duration=25.0 if SHORT else 50.0, dt=0.05)
fig = qf.plot.graphs(mine, mine_constraints)
res = qf.simulate(diamond, qf.ClosedFormSwitching(gain=1.0))
fig = qf.plot.coordinates(res, axis="x")
fig = qf.plot.mode_timeline(res)

# %% [markdown]
# ## A constraint you write: a corridor
#
# Any convex $g(q_{source}, q_{target}) \le 0$ works, given its two gradients and a
# threshold $\delta < 0$. Here `R2` must stay in the corridor $|x| \le 1$ m:
# $g = x_t^2 - 1$, $\partial g / \partial q_t = (2x_t, 0)$; the corridor does not depend
# on the source (we name `R1`), whose gradient is zero. With $\delta = -0.36$ the critical
# region begins at $|x| = 0.8$ m. The formation asks `R2` to sit 0.5 m left of `R1`.
# With the lead's goal at $x = -0.9$, `R2`'s set-point ($x = -1.4$) is outside the
# corridor and condition (1) refuses the scenario. With the goal at $x = -0.45$ the
# set-point ($x = -0.95$) is allowed but lies in the *critical* region: the scenario warns,
# and indeed the equilibrium is not the set-point — eq. 5 keeps pushing `R2` inward, and
# it settles where $\alpha\nabla g$ and $\nabla\phi$ balance.

# %%
def g_corridor(q_source, q_target):
    return q_target[0] ** 2 - 1.0


def dg_source(q_source, q_target):
    return np.zeros(2)


def dg_target(q_source, q_target):
    return np.array([2.0 * q_target[0], 0.0])


corridor = qf.ConvexConstraint("R1", "R2", g=g_corridor, grad_source=dg_source,
                               grad_target=dg_target, threshold=-0.36, name="corridor")
line = qf.scenarios.paper_line(stop_robot=None)


def walled(goal_x):
    formation = qf.FormationGraph(lead="R1", goal=(goal_x, 6.0), edges=[
        ("R1", "R2", (-0.5, -1.0)), ("R2", "R3", (0.0, -1.0))])
    return qf.Scenario(formation=formation, constraints=list(line.constraints) + [corridor],
                       initial={"R1": (0.0, 0.0), "R2": (-0.5, -1.0), "R3": (-0.5, -2.0)},
                       duration=40.0, dt=0.05)


try:
    walled(-0.9)
except qf.errors.ConditionOneError as err:
    print("refused:", err)
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    scenario = walled(-0.45)
print("warned:", caught[0].message)
res = qf.simulate(scenario, qf.ClosedFormSwitching(gain=1.0))
fig = qf.plot.constraint_values(res)
x_end, x_set = res.positions[-1, 1, 0], res.setpoints()[-1, 1, 0]
print(f"R2 ends at x = {x_end:.3f} m, its set-point is x = {x_set:.3f} m; "
      f"largest corridor g = {res.constraint_values[:, 2].max():.3f} (< 0: kept)")

# %% [markdown]
# ## Set-points that break condition (1)
#
# If the offsets put two robots farther apart than a constraint allows, no controller can
# reach the formation and keep the constraint: the scenario is refused, and the error
# names the edge and the distance.

# %%
try:
    qf.Scenario(
        formation=qf.FormationGraph(lead="R1", goal=(0, 6), edges=[("R1", "R2", (0.0, -2.0))]),
        constraints=[qf.RangeConstraint("R2", "R1", radius=1.6, critical_radius=1.3)],
        initial={"R1": (0, 0), "R2": (0, -1.0)})
except qf.errors.ConditionOneError as err:
    print(type(err).__name__, "—", err)

# %% [markdown]
# ## Robots that are not points
#
# The paper's robots are car-like. The controllers command the velocity of a reference
# point a distance $l$ ahead of the rear axle; a feedback linearisation turns it into a
# speed and a steering angle (`docs/design.md`, *Cars that steer*), within the steering
# limit. Potentials and
# constraints are evaluated on the reference points. Here the §VI experiment runs on
# cars of wheelbase 0.3 m with the reference point 0.15 m ahead and a 0.6 rad steering
# limit, with the goal moved off the line so that they have to turn. Arrows show headings.

# %%
car = qf.CarLike(wheelbase=0.3, reference_distance=0.15, max_speed=0.2,
                 max_steering_angle=0.6)
cars = qf.scenarios.paper_line(robot=car, goal=(3.0, 6.0), duration=30.0 if SHORT else 60.0)
res = qf.simulate(cars, qf.ClosedFormSwitching(gain=1.0))
fig = qf.plot.snapshots(res, times=(0.0, 10.0, 20.0, res.t[-1]))
steering = res.inputs[:, :, list(res.meta["input_names"]).index("steering")]
print(f"largest steering angle {abs(steering).max():.3f} rad (limit 0.6); "
      f"steps where a limit bound: {int(res.limited.sum())}; "
      f"largest constraint-edge distance {qf.metrics.summary(res)['max_distance']:.3f} m")
