"""Experiment specs and building: parsing, validation, registries, scenarios, sweeps, seeds."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import qpformation as qf
from qpformation.controllers import controller_names
from qpformation.experiment import (
    SHIPPED_DIR,
    experiment_path,
    instance_seed,
    load_experiment,
    parse_experiment,
    shipped_experiments,
)
from qpformation.model import cars

EXPERIMENTS = SHIPPED_DIR
ROOT = Path(__file__).resolve().parents[2]

PAPER_FULL = """
[experiment]
name = "line"
seed = 7

[scenario]
name = "line"
duration = 45.0
dt = 0.05
robot = { type = "single-integrator", max_speed = 0.2 }

[scenario.formation]
lead = "R1"
goal = [0.0, 6.0]
edges = [["R1", "R2", [0.0, -1.0]], ["R2", "R3", [0.0, -1.0]]]

[scenario.initial]
R1 = [0.0, 0.0]
R2 = [0.0, -1.0]
R3 = [0.0, -2.0]

[[scenario.constraints]]
source = "R2"
target = "R1"
radius = 1.6
critical_radius = 1.3

[[scenario.constraints]]
source = "R3"
target = "R2"
radius = 1.6
critical_radius = 1.3

[[scenario.faults]]
type = "stop"
robot = "R3"
start = 15.0
duration = 7.0

[[controllers]]
name = "closed-form"
"""

SWEEP = """
[experiment]
seed = 11

[scenario]
builtin = "random_tree"
duration = 5.0
dt = 0.05
goal_distance = 2.0

[sweep]
instances = 40
robots = [4, 9]
perturb = 0.05

[sweep.faults]
type = "stop"
count = [1, 2]
robots = "followers"
start = [1.0, 3.0]
duration = [0.5, 2.0]

[[controllers]]
name = "closed-form"
"""


def _qp_registered() -> bool:
    return "qp-exact" in controller_names() or "qp" in controller_names()


def _controller_kinds() -> set[str]:
    return set(controller_names())


@pytest.mark.parametrize("name", ["paper", "fig1", "failure", "sweep", "paper_car",
                                  "paper_car_sensing", "paper_blind"])
def test_shipped_experiments_load(name: str) -> None:
    path = EXPERIMENTS / f"{name}.toml"
    text = path.read_text()
    assert text.lstrip().startswith("#"), f"{name}.toml must open with a comment block"
    kinds = {line.split('"')[1].partition(":")[0] for line in text.splitlines()
             if line.strip().startswith("name = \"") and "qp" in line}
    missing = kinds - _controller_kinds()
    assert not missing, f"controllers {sorted(missing)} of {name}.toml are not registered"
    ex = load_experiment(path)
    assert ex.name == name
    assert ex.scenario(0).network.n >= 3
    every = {"closed-form", "qp-exact", "qp-osqp", "qp-cvxpy", "qp-qpsolvers:daqp"}
    if name in ("paper", "sweep"):
        assert every <= {c.name for c in ex.controllers}
    if name == "sweep":
        assert ex.instances >= 200


def test_paper_toml_is_the_builtin_paper_line() -> None:
    text = (EXPERIMENTS / "paper.toml").read_text()
    head = text.split("[[controllers]]")[0] + '[[controllers]]\nname = "closed-form"\n'
    ex = parse_experiment(head, source="paper.toml")
    a = ex.scenario(0)
    b = qf.scenarios.paper_line()
    assert a.to_dict() | {"name": ""} == b.to_dict() | {"name": ""}


def test_full_definition_equals_builtin() -> None:
    ex = parse_experiment(PAPER_FULL, source="line.toml")
    a = ex.scenario(0)
    b = qf.scenarios.paper_line()
    ctrl = qf.ClosedFormSwitching()
    ra, rb = qf.simulate(a, ctrl), qf.simulate(b, ctrl)
    np.testing.assert_array_equal(ra.positions, rb.positions)
    np.testing.assert_array_equal(ra.modes, rb.modes)
    assert ex.name == "line" and ex.seed == 7 and ex.instances == 1 and not ex.is_sweep


def test_edges_as_tables_and_for_good_faults() -> None:
    text = PAPER_FULL.replace(
        'edges = [["R1", "R2", [0.0, -1.0]], ["R2", "R3", [0.0, -1.0]]]',
        'edges = [{leader = "R1", follower = "R2", offset = [0.0, -1.0]},'
        ' {leader = "R2", follower = "R3", offset = [0.0, -1.0]}]'
    ).replace("duration = 7.0", 'duration = "inf"')
    scen = parse_experiment(text).scenario(0)
    assert scen.formation.edges[1] == ("R2", "R3", (0.0, -1.0))
    assert math.isinf(scen.faults[0].duration)


def test_builtin_overrides_reach_the_builtin() -> None:
    text = """
[scenario]
builtin = "paper_line"
n = 4
radius = 2.0
critical_radius = 1.5
duration = 10.0
stop_robot = "R2"
[[controllers]]
name = "closed-form"
"""
    scen = parse_experiment(text).scenario(0)
    assert scen.robots == ("R1", "R2", "R3", "R4")
    assert {c.radius for c in scen.constraints} == {2.0}  # type: ignore[attr-defined]
    assert scen.faults == (qf.Stop("R2", 15.0, 7.0),)
    assert scen.duration == 10.0


def test_instance_seeds_are_derived_and_distinct() -> None:
    seeds = [instance_seed(5, k) for k in range(500)]
    assert len(set(seeds)) == 500
    assert seeds == [instance_seed(5, k) for k in range(500)]
    assert seeds[:10] != [instance_seed(6, k) for k in range(10)]
    spawned = np.random.SeedSequence(5).spawn(3)
    assert [int(s.generate_state(1, dtype=np.uint32)[0]) for s in spawned] == seeds[:3]


def test_sweep_instances_are_reproducible_and_within_ranges() -> None:
    ex = parse_experiment(SWEEP, source="sweep.toml")
    assert ex.instances == 40 and ex.is_sweep
    sizes = set()
    for k in range(ex.instances):
        a, b = ex.scenario(k), ex.scenario(k)
        assert a.to_dict() == b.to_dict()
        n = a.network.n
        sizes.add(n)
        assert 4 <= n <= 9
        assert 1 <= len(a.faults) <= 2
        robots = [f.robot for f in a.faults]
        assert len(set(robots)) == len(robots)
        assert a.formation.lead not in robots
        for f in a.faults:
            assert isinstance(f, qf.Stop)
            assert 1.0 <= f.start <= 3.0 and 0.5 <= f.duration <= 2.0
        # the perturbation moves every robot by at most 5 cm from the tree's set-points
        tree = qf.scenarios.random_tree(n, seed=ex.seed_of(k), goal_distance=2.0)
        d = np.abs(a.initial_positions() - tree.initial_positions())
        assert d.max() <= 0.05 and d.max() > 0
    assert len(sizes) > 2
    assert ex.scenario(0).to_dict() != ex.scenario(1).to_dict()


def test_sweep_on_a_builtin_jitters_and_adds_slow_faults() -> None:
    text = """
[scenario]
builtin = "paper_line"
stop_robot = false
duration = 5.0
[sweep]
instances = 5
perturb = 0.1
[sweep.faults]
type = "slow"
robots = ["R2", "R3"]
start = 1.0
duration = "inf"
factor = [0.2, 0.4]
[[controllers]]
name = "closed-form"
"""
    ex = parse_experiment(text)
    for k in range(5):
        s = ex.scenario(k)
        (f,) = s.faults
        assert isinstance(f, qf.Slow) and f.robot in ("R2", "R3")
        assert math.isinf(f.duration) and 0.2 <= f.factor <= 0.4 and f.start == 1.0


@pytest.mark.parametrize("type_name", ["single-integrator", "SingleIntegrator",
                                       "single_integrator", "singleintegrator"])
def test_robot_type_names_map_to_the_model(type_name: str) -> None:
    text = PAPER_FULL.replace('type = "single-integrator", max_speed = 0.2',
                              f'type = "{type_name}", max_speed = 0.3')
    assert parse_experiment(text).scenario(0).robot == qf.SingleIntegrator(0.3)


def test_car_and_unicycle_types_map_to_their_models() -> None:
    text = PAPER_FULL.replace('type = "single-integrator", max_speed = 0.2',
                              'type = "car", max_speed = 0.25, wheelbase = 0.4')
    robot = parse_experiment(text).scenario(0).robot
    assert robot == cars.CarLike(max_speed=0.25, wheelbase=0.4)
    text = PAPER_FULL.replace('type = "single-integrator", max_speed = 0.2',
                              'type = "unicycle", reference_distance = 0.2')
    assert parse_experiment(text).scenario(0).robot == cars.Unicycle(reference_distance=0.2)
    text = PAPER_FULL.replace('type = "single-integrator", max_speed = 0.2',
                              'type = "car", wheel_base = 0.4')
    with pytest.raises(qf.errors.ExperimentError,
                       match=r"scenario.robot.wheel_base: CarLike takes no "
                                                 r"parameter 'wheel_base'"):
        parse_experiment(text)


def test_robots_table_gives_each_robot_its_model() -> None:
    text = PAPER_FULL.replace('[scenario.formation]', """[scenario.robots]
R1 = { type = "car", max_speed = 0.25 }
R3 = { type = "unicycle" }

[scenario.formation]""")
    sc = parse_experiment(text).scenario(0)
    assert isinstance(sc.robot, qf.MixedTeam)
    assert sc.robot.models == (cars.CarLike(max_speed=0.25), qf.SingleIntegrator(0.2),
                               cars.Unicycle())
    builtin = """
[scenario]
builtin = "paper_line"

[scenario.robots]
R1 = { type = "car" }
R2 = { type = "unicycle" }
R3 = { type = "single-integrator", max_speed = 0.3 }

[[controllers]]
name = "closed-form"
"""
    sc = parse_experiment(builtin).scenario(0)
    assert sc.network.models == ("CarLike", "Unicycle", "SingleIntegrator")
    np.testing.assert_array_equal(sc.network.max_speeds, [0.2, 0.2, 0.3])
    with pytest.raises(qf.errors.ExperimentError,
                       match="scenario.robots: no model for robot 'R3': name every robot"):
        parse_experiment(builtin.replace('R3 = { type = "single-integrator", max_speed = 0.3 }',
                                         ""))
    with pytest.raises(qf.errors.ExperimentError,
                       match="scenario.robots.R9: unknown robot 'R9'"):
        parse_experiment(builtin.replace("R3 =", "R9 ="))
    with pytest.raises(qf.errors.ExperimentError,
                       match="scenario.robots.R2.type: unknown robot model 'bike'"):
        parse_experiment(builtin.replace('R2 = { type = "unicycle" }', 'R2 = { type = "bike" }'))


def test_sweep_models_draw_a_model_per_robot_or_per_team() -> None:
    base = SWEEP.replace("[sweep.faults]", """headings = "random"

[[sweep.models]]
type = "car"

[[sweep.models]]
type = "single-integrator"
share = 3.0

[sweep.faults]""")
    ex = parse_experiment(base)
    kinds = []
    for k in range(ex.instances):
        sc = ex.scenario(k)
        kinds += list(sc.network.models)
        heads = sc.initial_headings()
        assert ((heads >= -np.pi) & (heads < np.pi)).all() and len(set(heads)) == len(heads)
        assert ex.scenario(k).robot == sc.robot                  # reproducible
    share = kinds.count("SingleIntegrator") / len(kinds)
    assert 0.65 < share < 0.85                                   # 3 : 1
    team = parse_experiment(base.replace('headings = "random"',
                                         'headings = "random"\nmodels_per = "team"'))
    per_team = [set(team.scenario(k).network.models) for k in range(team.instances)]
    assert all(len(m) == 1 for m in per_team) and len(set.union(*per_team)) == 2
    # the draws of everything else are as without the models
    plain = parse_experiment(SWEEP)
    for k in range(5):
        assert plain.scenario(k).initial == ex.scenario(k).initial
        assert plain.scenario(k).faults == ex.scenario(k).faults


def test_every_fault_type_of_the_library_by_name() -> None:
    text = PAPER_FULL.replace(
        '[[scenario.faults]]\ntype = "stop"\nrobot = "R3"\nstart = 15.0\nduration = 7.0',
        '[[scenario.faults]]\ntype = "fail"\nrobot = "R3"\nat = 15.0\n'
        '[[scenario.faults]]\ntype = "sensor-dropout"\nrobot = "R2"\nstart = 5.0\n'
        'duration = 2.0\n'
        '[[scenario.faults]]\ntype = "Slow"\nrobot = "R1"\nstart = 1.0\nduration = 1.0\n'
        'factor = 0.3\n'
        '[[scenario.faults]]\ntype = "stop"\nrobot = "R1"\nstart = 30.0\n')
    faults = parse_experiment(text).scenario(0).faults
    assert faults[0] == qf.model.faults.Fail("R3", 15.0)
    assert faults[1] == qf.model.faults.SensorDropout("R2", 5.0, 2.0)
    assert faults[2] == qf.Slow("R1", 1.0, 1.0, 0.3)
    assert faults[3] == qf.Stop("R1", 30.0) and math.isinf(faults[3].duration)
    bad = text.replace("at = 15.0", "at = 15.0\nduration = 3.0")
    with pytest.raises(qf.errors.ExperimentError,
                       match=r"scenario.faults\[0\].duration: unknown key"):
        parse_experiment(bad)


def test_sweep_of_failures_for_good() -> None:
    text = PAPER_FULL + ('[sweep]\ninstances = 3\n[sweep.faults]\ntype = "fail"\n'
                         'start = [1.0, 2.0]\n')
    ex = parse_experiment(text)
    for k in range(3):
        added = ex.scenario(k).faults[1:]
        assert len(added) == 1 and isinstance(added[0], qf.model.faults.Fail)
        assert 1.0 <= added[0].start <= 2.0


def test_sensing_table_maps_to_a_sensing_model() -> None:
    text = PAPER_FULL + '\n'
    text = text.replace("[scenario.formation]", '[scenario.sensing]\ntype = "perfect"\n\n'
                                                "[scenario.formation]")
    assert parse_experiment(text).scenario(0).sensing == qf.PerfectSensing()
    noisy = text.replace('type = "perfect"', 'type = "noisy"\nnoise_std = 0.01\nlatency = 0.1')
    assert parse_experiment(noisy).scenario(0).sensing == qf.sim.sensors.Sensing(noise_std=0.01,
                                                                            latency=0.1)


def test_controller_params_and_labels() -> None:
    text = PAPER_FULL.replace('[[controllers]]\nname = "closed-form"\n',
                              '[[controllers]]\nname = "closed-form"\ngain = 2.0\n'
                              '[[controllers]]\nname = "closed-form"\nlabel = "cf-sum"\n'
                              'critical = "sum"\n')
    ex = parse_experiment(text)
    assert [c.label for c in ex.controllers] == ["closed-form", "cf-sum"]
    assert ex.controller("closed-form").make().gain == 2.0  # type: ignore[attr-defined]
    assert ex.controller("cf-sum").make().critical == "sum"  # type: ignore[attr-defined]
    with pytest.raises(qf.errors.ExperimentError, match="no controller 'x'"):
        ex.controller("x")


def test_controller_instances_are_the_first_of_the_sweep() -> None:
    text = SWEEP + ('[[controllers]]\nname = "closed-form"\nlabel = "cf-few"\n'
                    'instances = 7\n[[controllers]]\nname = "closed-form"\nlabel = "cf-all"\n'
                    'instances = 40\n')
    ex = parse_experiment(text)
    assert [c.instances for c in ex.controllers] == [40, 7, 40]
    assert ex.runs == 87
    assert ex.controller("cf-few").params == {}      # not a parameter of the controller
    assert ex.fingerprint() != parse_experiment(text.replace("instances = 7",
                                                             "instances = 8")).fingerprint()
    one = parse_experiment(PAPER_FULL.replace('name = "closed-form"',
                                              'name = "closed-form"\ninstances = 1'))
    assert one.controllers[0].instances == 1 and one.runs == 1
    assert parse_experiment(PAPER_FULL).controllers[0].instances == 1


def test_fingerprint_follows_the_definition_not_the_comments() -> None:
    a = parse_experiment(PAPER_FULL)
    b = parse_experiment("# a comment\n" + PAPER_FULL)
    c = parse_experiment(PAPER_FULL.replace("seed = 7", "seed = 8"))
    assert a.fingerprint() == b.fingerprint() != c.fingerprint()


BAD_CASES: list[tuple[str, str, str]] = [
    ("missing scenario", '[[controllers]]\nname = "closed-form"\n', "scenario: missing key"),
    ("missing controllers", '[scenario]\nbuiltin = "paper_line"\n',
     "controllers: missing key"),
    ("unknown top key", PAPER_FULL + "\n[extra]\na = 1\n", "extra: unknown key"),
    ("unknown scenario key", PAPER_FULL.replace("dt = 0.05", "dt = 0.05\nspeed = 2"),
     "scenario.speed: unknown key"),
    ("wrong type dt", PAPER_FULL.replace("dt = 0.05", 'dt = "fast"'),
     "scenario.dt: expected a number, got string 'fast'"),
    ("zero dt", PAPER_FULL.replace("dt = 0.05", "dt = 0"), "scenario.dt: must be > 0, got 0"),
    ("dt over duration", PAPER_FULL.replace("dt = 0.05", "dt = 50.0"),
     "scenario.dt: must not exceed scenario.duration"),
    ("bad point", PAPER_FULL.replace("R2 = [0.0, -1.0]", "R2 = [0.0]"),
     "scenario.initial.R2: expected a point [x, y]"),
    ("unknown robot in an edge", PAPER_FULL.replace('["R2", "R3", [0.0, -1.0]]',
                                                    '["R2", "R9", [0.0, -1.0]]'),
     "scenario.formation.edges[1][1]: unknown robot 'R9'"),
    ("unknown constraint robot", PAPER_FULL.replace('source = "R3"', 'source = "R7"'),
     "scenario.constraints[1].source: unknown robot 'R7'"),
    ("constraint missing radius", PAPER_FULL.replace("radius = 1.6\ncritical_radius = 1.3\n\n"
                                                     "[[scenario.constraints]]",
                                                     "critical_radius = 1.3\n\n"
                                                     "[[scenario.constraints]]"),
     "scenario.constraints[0].radius: missing key"),
    ("critical radius too big", PAPER_FULL.replace("critical_radius = 1.3", "critical_radius"
                                                   " = 1.7", 1),
     "scenario.constraints[0]: constraint R2->R1: critical_radius (1.7) must be smaller"),
    ("two leaders", PAPER_FULL.replace('["R2", "R3", [0.0, -1.0]]',
                                       '["R2", "R3", [0.0, -1.0]], ["R1", "R3", [1.0, -1.0]]'),
     "scenario.formation: robot 'R3' has two leaders"),
    ("condition one", PAPER_FULL.replace('["R2", "R3", [0.0, -1.0]]', '["R2", "R3", [0.0, '
                                         '-2.0]]'),
     "scenario: set-points violate condition (1) on constraint R3->R2"),
    ("unknown fault type", PAPER_FULL.replace('type = "stop"', 'type = "explode"'),
     "scenario.faults[0].type: unknown fault 'explode'"),
    ("fault before zero", PAPER_FULL.replace("start = 15.0", "start = -1.0"),
     "scenario.faults[0].start: must be >= 0, got -1.0"),
    ("unknown robot model", PAPER_FULL.replace('type = "single-integrator"', 'type = "tank"'),
     "scenario.robot.type: unknown robot model 'tank'"),
    ("model keyword", PAPER_FULL.replace("max_speed = 0.2", "top_speed = 0.2"),
     "scenario.robot.top_speed: SingleIntegrator takes no parameter 'top_speed'"),
    ("model value", PAPER_FULL.replace("max_speed = 0.2", "max_speed = -0.2"),
     "scenario.robot: SingleIntegrator.max_speed must be > 0"),
    ("unknown builtin", '[scenario]\nbuiltin = "circle"\n[[controllers]]\nname = "closed-form"\n',
     "scenario.builtin: unknown builtin scenario 'circle'"),
    ("builtin override type", '[scenario]\nbuiltin = "paper_line"\nradius = "big"\n'
                              '[[controllers]]\nname = "closed-form"\n',
     "scenario.radius: expected a number, got string 'big'"),
    ("builtin unknown key", '[scenario]\nbuiltin = "paper_line"\nwidth = 2\n'
                            '[[controllers]]\nname = "closed-form"\n',
     "scenario.width: unknown key for builtin 'paper_line'"),
    ("random tree without n", '[scenario]\nbuiltin = "random_tree"\n'
                              '[[controllers]]\nname = "closed-form"\n',
     "scenario.n: missing key"),
    ("builtin with full keys", '[scenario]\nbuiltin = "paper_line"\n[scenario.initial]\nR1 = '
                               '[0, 0]\n[[controllers]]\nname = "closed-form"\n',
     "scenario.initial: a builtin scenario takes overrides"),
    ("empty controllers", 'controllers = []\n[scenario]\nbuiltin = "paper_line"\n',
     "controllers: expected a non-empty array"),
    ("controllers not an array", '[scenario]\nbuiltin = "paper_line"\n[controllers]\n'
                                 'name = "closed-form"\n',
     "controllers: expected a non-empty array"),
    ("unknown controller", PAPER_FULL.replace('name = "closed-form"', 'name = "pid"'),
     "controllers[0].name: unknown controller 'pid'"),
    ("controller parameter", PAPER_FULL.replace('name = "closed-form"',
                                                'name = "closed-form"\nspeed = 3'),
     "controllers[0].name: controller 'closed-form'"),
    ("controller value", PAPER_FULL.replace('name = "closed-form"',
                                            'name = "closed-form"\ngain = -1.0'),
     "controllers[0].name: ClosedFormSwitching.gain must be > 0"),
    ("duplicate label", PAPER_FULL + '[[controllers]]\nname = "closed-form"\n',
     "controllers[1].label: duplicate controller label 'closed-form'"),
    ("sweep robots on a non-tree", PAPER_FULL + "[sweep]\ninstances = 3\nrobots = [3, 5]\n",
     "sweep.robots: a team-size range needs"),
    ("sweep instances type", PAPER_FULL + "[sweep]\ninstances = 2.5\n",
     "sweep.instances: expected an integer, got number 2.5"),
    ("sweep fault robot", PAPER_FULL + '[sweep]\n[sweep.faults]\nrobots = ["R8"]\nstart = 1.0'
                                       '\nduration = 1.0\n',
     "sweep.faults.robots: unknown robot 'R8'"),
    ("sweep fault range", PAPER_FULL + "[sweep]\n[sweep.faults]\nstart = [5.0, 1.0]\n"
                                       "duration = 1.0\n",
     "sweep.faults.start: expected low <= high"),
    ("sweep inf range", PAPER_FULL + '[sweep]\n[sweep.faults]\nstart = 1.0\n'
                                     'duration = [1.0, "inf"]\n',
     "sweep.faults.duration: a range cannot end at \"inf\""),
    ("controller instances over the sweep's",
     SWEEP + '[[controllers]]\nname = "closed-form"\nlabel = "cf"\ninstances = 41\n',
     "controllers[1].instances: must be <= sweep.instances (40), got 41"),
    ("controller instances zero",
     SWEEP + '[[controllers]]\nname = "closed-form"\nlabel = "cf"\ninstances = 0\n',
     "controllers[1].instances: must be >= 1, got 0"),
    ("controller instances negative",
     SWEEP.replace('name = "closed-form"', 'name = "closed-form"\ninstances = -3'),
     "controllers[0].instances: must be >= 1, got -3"),
    ("controller instances not an integer",
     SWEEP.replace('name = "closed-form"', 'name = "closed-form"\ninstances = 2.5'),
     "controllers[0].instances: expected an integer, got number 2.5"),
    ("controller instances a string",
     SWEEP.replace('name = "closed-form"', 'name = "closed-form"\ninstances = "all"'),
     "controllers[0].instances: expected an integer, got string 'all'"),
    ("controller instances a boolean",
     SWEEP.replace('name = "closed-form"', 'name = "closed-form"\ninstances = true'),
     "controllers[0].instances: expected an integer, got boolean True"),
    ("controller instances without a sweep",
     PAPER_FULL.replace('name = "closed-form"', 'name = "closed-form"\ninstances = 2'),
     "controllers[0].instances: must be 1 without a [sweep] (the experiment has one "
     "scenario instance), got 2"),
    ("controller instances over a one-instance sweep",
     PAPER_FULL.replace('name = "closed-form"', 'name = "closed-form"\ninstances = 3')
     + "[sweep]\nperturb = 0.01\n",
     "controllers[0].instances: must be <= sweep.instances (1), got 3"),
    ("sweep models not a list", SWEEP.replace("[sweep.faults]", "models = 3\n[sweep.faults]"),
     "sweep.models: expected a non-empty array of robot tables"),
    ("sweep model share", SWEEP.replace("[sweep.faults]", "[[sweep.models]]\ntype = \"car\"\n"
                                        "share = 0\n[sweep.faults]"),
     "sweep.models[0].share: must be > 0"),
    ("sweep models with a robot", SWEEP.replace("goal_distance = 2.0", "goal_distance = 2.0\n"
                                                "robot = { type = \"car\" }").replace(
        "[sweep.faults]", "[[sweep.models]]\ntype = \"car\"\n[sweep.faults]"),
     "sweep.models: the sweep draws the robot models"),
    ("sweep models_per", SWEEP.replace("[sweep.faults]", "models_per = \"team\"\n"
                                       "[sweep.faults]"),
     "sweep.models_per: needs sweep.models"),
    ("sweep headings", SWEEP.replace("[sweep.faults]", "headings = \"north\"\n[sweep.faults]"),
     "sweep.headings: expected \"given\" or \"random\""),
    ("not toml", "this is = not [toml", "not a TOML file"),
]


@pytest.mark.parametrize("case,text,message", BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_malformed_experiments_name_the_file_and_key(case: str, text: str, message: str
                                                     ) -> None:
    with pytest.raises(qf.errors.ExperimentError) as info:
        parse_experiment(text, source="bad.toml")
    msg = str(info.value)
    assert msg.startswith("bad.toml: "), msg
    assert message in msg, msg
    assert "\n" not in msg
    assert isinstance(info.value, ValueError)


def test_unknown_qp_backend_is_an_experiment_error() -> None:
    assert "qp-qpsolvers" in controller_names()
    text = PAPER_FULL.replace('name = "closed-form"', 'name = "qp-qpsolvers:nosuchsolver"')
    with pytest.raises(qf.errors.ExperimentError, match=r"bad.toml: controllers\[0\]"):
        parse_experiment(text, source="bad.toml")


def test_missing_file_and_not_utf8(tmp_path: Path) -> None:
    with pytest.raises(qf.errors.ExperimentError, match="nope.toml: cannot read"):
        load_experiment(tmp_path / "nope.toml")
    p = tmp_path / "bin.toml"
    p.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(qf.errors.ExperimentError, match="bin.toml: not a TOML file"):
        load_experiment(p)


def test_instance_out_of_range() -> None:
    ex = parse_experiment(PAPER_FULL, source="x.toml")
    for bad in (-1, 1, 1.5, True):
        bad_any: Any = bad
        with pytest.raises(qf.errors.ExperimentError, match=r"x.toml: instance must be an integer "
                                                     r"in \[0, 0\]"):
            ex.scenario(bad_any)


def test_unsafe_start_warnings_are_recorded_not_shown() -> None:
    text = PAPER_FULL.replace("R3 = [0.0, -2.0]", "R3 = [0.0, -2.8]")
    ex = parse_experiment(text)
    msgs = ex.scenario_warnings(0)
    assert any("unsafe region" in m for m in msgs)


def test_paper_car_experiments_differ_only_in_sensing() -> None:
    car = load_experiment(EXPERIMENTS / "paper_car.toml")
    noisy = load_experiment(EXPERIMENTS / "paper_car_sensing.toml")
    a, b = car.scenario(0), noisy.scenario(0)
    assert type(a.robot).__name__ == "CarLike" and a.robot == b.robot
    assert a.sensing is None
    assert b.sensing == qf.Sensing(noise_std=0.02, latency=0.1, loss_probability=0.1,
                                   sensing_range=2.0)
    assert noisy.instances == 20 and len({noisy.seed_of(k) for k in range(20)}) == 20
    assert [c.label for c in car.controllers] == [c.label for c in noisy.controllers]


def test_shipped_experiments_are_found_by_name_and_by_repository_path(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    names = set(shipped_experiments())
    assert {"paper", "fig1", "failure", "sweep", "paper_car", "paper_car_sensing"} <= names
    monkeypatch.chdir(tmp_path)  # any folder
    assert experiment_path("paper") == SHIPPED_DIR / "paper.toml"
    # a path names a file, never a shipped experiment by another route
    with pytest.raises(qf.errors.ExperimentError, match="experiments/paper.toml: cannot read"):
        load_experiment("experiments/paper.toml")
    assert load_experiment("fig1").name == "fig1"
    own = tmp_path / "experiments"
    own.mkdir()
    (own / "paper.toml").write_text(PAPER_FULL)  # a file that exists is read as it is
    assert load_experiment("experiments/paper.toml").name == "line"
    with pytest.raises(qf.errors.ExperimentError, match=r"unknown experiment 'papr'; did you mean "
                                                 r"'paper'\? shipped: \["):
        load_experiment("papr")
    with pytest.raises(qf.errors.ExperimentError, match="nope.toml: cannot read"):
        load_experiment("nope.toml")


def test_the_experiment_files_ship_as_package_data() -> None:
    text = (ROOT / "pyproject.toml").read_text()
    assert 'package-dir = { "qpformation.experiments" = "experiments" }' in text
    assert '"qpformation.experiments" = ["*.toml"]' in text
    assert {p.name for p in SHIPPED_DIR.glob("*.toml")} == {
        p.name for p in (ROOT / "experiments").glob("*.toml")}
    assert (ROOT / "experiments" / "README.md").is_file()


@pytest.mark.parametrize("old, new, message", [
    ('type = "single-integrator"', 'type = "single-integrater"',
     "scenario.robot.type: unknown robot model 'single-integrater'; did you mean "
     "'single-integrator'? known: ['car', 'single-integrator', 'unicycle']"),
    ('type = "stop"', 'type = "stpo"',
     "scenario.faults[0].type: unknown fault 'stpo'; did you mean 'stop'? known: "),
    ('name = "closed-form"', 'name = "closed-from"',
     "controllers[0].name: unknown controller 'closed-from'; did you mean 'closed-form'? "
     "known: ["),
    ("dt = 0.05", "dtt = 0.05", "scenario.dtt: unknown key; did you mean 'dt'? expected one "
                                "of ["),
    ("max_speed = 0.2", "max_sped = 0.2", "scenario.robot.max_sped: SingleIntegrator takes no "
                                          "parameter 'max_sped'; did you mean 'max_speed'?"),
])
def test_typos_get_the_nearest_name(old: str, new: str, message: str) -> None:
    text = PAPER_FULL.replace(old, new, 1)
    with pytest.raises(qf.errors.ExperimentError) as exc:
        parse_experiment(text, source="t.toml")
    assert str(exc.value).startswith(f"t.toml: {message}"), str(exc.value)


def test_one_registry_per_kind_names_every_class() -> None:
    from qpformation.experiment import FAULTS, ROBOT_MODELS, SENSING_MODELS

    assert set(ROBOT_MODELS.values()) == {qf.SingleIntegrator, qf.Unicycle, qf.CarLike}
    assert set(FAULTS.values()) == {qf.Stop, qf.Slow, qf.Fail, qf.SensorDropout}
    assert set(SENSING_MODELS.values()) == {qf.PerfectSensing, qf.Sensing}
