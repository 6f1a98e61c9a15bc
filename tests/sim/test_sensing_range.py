"""Distance-limited sensing: a sensing range and noise that grows with distance (§VI).

Run with ``-s`` to see the measured numbers.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest

import qpformation as qf
from qpformation.experiment import parse_experiment
from qpformation.sim.sensors import make_sensor

DT = 0.05


def _net():
    return qf.scenarios.paper_line(stop_duration=0.0, stop_robot=None, duration=5.0).network


def _views(sensing, positions_at, steps, seed=0):
    """Feed a sensor scripted true positions (n, 2); stack its views and flags."""
    net = _net()
    sensor = make_sensor(sensing, net, DT, seed, ())
    out: dict[str, list] = {k: [] for k in ("q", "leader", "source", "target", "seen_leader",
                                            "seen_source", "seen_target")}
    for k in range(steps):
        q = positions_at(k * DT)
        vw = sensor.observe(k * DT, q)
        out["q"].append(q)
        out["leader"].append(vw.leader)
        out["source"].append(vw.source)
        out["target"].append(vw.target)
        for key, val in vw.seen().items():
            out[key].append(val)
    return net, {k: np.array(v) for k, v in out.items()}


def _apart(t):
    """R3 walks away from R2 at 0.5 m/s from 1 m: beyond 2 m after t = 2 s."""
    return np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.0 - 0.5 * t]])


# --------------------------------------------------------------------------------------
# bad input


@pytest.mark.parametrize("kwargs, match", [
    ({"sensing_range": float("nan")}, "Sensing.sensing_range"),
    ({"sensing_range": -2.0}, "Sensing.sensing_range"),
    ({"sensing_range": 0.0}, "Sensing.sensing_range"),
    ({"sensing_range": float("-inf")}, "Sensing.sensing_range"),
    ({"noise_per_metre": float("nan")}, "Sensing.noise_per_metre"),
    ({"noise_per_metre": float("inf")}, "Sensing.noise_per_metre"),
    # σ(d) = 0.01 − 0.01·d: negative beyond 1 m, and the range is unlimited
    ({"noise_std": 0.01, "noise_per_metre": -0.01}, r"noise_per_metre.*beyond d = 1 m"),
    # ... and within a 2 m range
    ({"noise_std": 0.01, "noise_per_metre": -0.01, "sensing_range": 2.0},
     r"noise_per_metre.*within sensing_range 2 m"),
])
def test_bad_range_or_noise_law(kwargs, match):
    with pytest.raises(qf.QPFormationError, match=match) as exc:
        qf.Sensing(**kwargs)
    assert isinstance(exc.value, ValueError)


def test_bad_range_type():
    with pytest.raises(qf.QPFormationError, match="Sensing.sensing_range") as exc:
        qf.Sensing(sensing_range="2 m")  # type: ignore[arg-type]
    assert isinstance(exc.value, TypeError)


def test_noise_that_falls_with_distance_within_the_range_is_allowed():
    s = qf.Sensing(noise_std=0.02, noise_per_metre=-0.01, sensing_range=2.0)   # σ(2 m) = 0
    assert s.to_dict()["noise_per_metre"] == -0.01


def test_range_shorter_than_a_constraint_warns_naming_it():
    sc = qf.scenarios.paper_line(duration=1.0, sensing=qf.Sensing(sensing_range=1.5))
    with pytest.warns(qf.errors.SensingRangeWarning, match=r"R2->R1.*radius 1.6 m.*1.5 m"
                      r".*\(and 1 more edges\)"):
        qf.simulate(sc, qf.ClosedFormSwitching())
    with warnings.catch_warnings():
        warnings.simplefilter("error", qf.errors.SensingRangeWarning)
        qf.simulate(sc.replace(sensing=qf.Sensing(sensing_range=2.0)), qf.ClosedFormSwitching())


# --------------------------------------------------------------------------------------
# off: the existing streams are unchanged


@pytest.mark.parametrize("base", [
    qf.Sensing(noise_std=0.02), qf.Sensing(loss_probability=0.3),
    qf.Sensing(noise_std=0.02, latency=0.1, loss_probability=0.1)])
def test_a_range_never_reached_changes_no_draw(base):
    """A 100 m range, never reached, gives the very views of no range (same seed)."""
    ranged = dataclasses.replace(base, sensing_range=100.0)
    _, a = _views(base, _apart, 60, seed=7)
    _, b = _views(ranged, _apart, 60, seed=7)
    for key in ("leader", "source", "target", "seen_leader", "seen_source", "seen_target"):
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    assert not ranged.exact and base.exact is False


def test_default_is_unlimited():
    s = qf.Sensing()
    assert math.isinf(s.sensing_range) and s.noise_per_metre == 0.0 and s.exact
    assert s.to_dict()["sensing_range"] is None


# --------------------------------------------------------------------------------------
# the range


def test_beyond_the_range_the_last_view_is_held_and_flagged():
    net, out = _views(qf.Sensing(sensing_range=2.0), _apart, 80)
    q = out["q"]
    r3, r2 = net.index("R3"), net.index("R2")
    d = np.linalg.norm(q[:, r3] - q[:, r2], axis=1)
    inside = d <= 2.0
    assert inside[:40].all() and not inside[41:].any()          # crosses 2 m at t = 2 s
    last = int(np.flatnonzero(inside)[-1])
    # R2 keeps R3 in range (edge R3 -> R2): the target's view of its source
    e = [k for k, c in enumerate(net.constraints) if c.label == "R3->R2"][0]
    np.testing.assert_array_equal(out["source"][inside, e], q[inside, r3])
    np.testing.assert_array_equal(out["source"][~inside, e],
                                  np.broadcast_to(q[last, r3], out["source"][~inside, e].shape))
    np.testing.assert_array_equal(out["seen_source"][:, e], inside)
    # the source's view of its target (the sampled filter's) and the follower's view of
    # its leader (R3 follows R2) are cut alike
    np.testing.assert_array_equal(out["seen_target"][:, e], inside)
    np.testing.assert_array_equal(out["target"][~inside, e],
                                  np.broadcast_to(q[last, r2], out["target"][~inside, e].shape))
    np.testing.assert_array_equal(out["seen_leader"][:, r3], inside)
    np.testing.assert_array_equal(out["leader"][~inside, r3],
                                  np.broadcast_to(q[last, r2], out["leader"][~inside, r3].shape))
    # the other views are untouched, and the lead's own row is always fresh
    other = [k for k in range(net.m) if k != e]
    assert out["seen_source"][:, other].all() and out["seen_target"][:, other].all()
    assert out["seen_leader"][:, net.lead].all()


def test_the_robots_start_knowing_each_other_at_any_range():
    far = lambda t: np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -4.0]])   # noqa: E731
    net, out = _views(qf.Sensing(sensing_range=2.0), far, 3)
    assert out["seen_source"][0].all()
    np.testing.assert_array_equal(out["source"][2], out["source"][0])


# --------------------------------------------------------------------------------------
# noise that grows with distance


@pytest.mark.parametrize("gap", [0.5, 1.0, 1.9])
def test_noise_std_grows_with_distance(gap):
    """σ(d) = σ0 + σ1·d on every kind of view (leader, source, target)."""
    s0, s1 = 0.01, 0.02
    still = lambda t: np.array([[0.0, 0.0], [0.0, -gap], [0.0, -2 * gap]])   # noqa: E731
    net, out = _views(qf.Sensing(noise_std=s0, noise_per_metre=s1, sensing_range=2.0),
                      still, 1500, seed=3)
    q = out["q"]
    res = np.concatenate([
        (out["leader"] - q[:, net.leader])[:, ~net.is_lead].reshape(-1, 2),
        (out["source"] - q[:, net.source]).reshape(-1, 2),
        (out["target"] - q[:, net.target]).reshape(-1, 2)])
    sigma = s0 + s1 * gap
    print(f"\nd = {gap} m: measured σ {res.std():.6f} m, σ0 + σ1·d = {sigma:.5f} m "
          f"({len(res) * 2} draws)")
    # 18000 draws: the sample std is within 3 % of σ (≈5 standard errors)
    assert abs(res.std() / sigma - 1) < 0.03


# --------------------------------------------------------------------------------------
# the simulator and the result


def test_the_run_records_what_was_seen(tmp_path):
    sens = qf.Sensing(sensing_range=1.62, noise_std=0.01, noise_per_metre=0.02)
    sc = qf.scenarios.paper_line(stop_duration=20.0, duration=65.0, sensing=sens)
    r = qf.simulate(sc, qf.ClosedFormSwitching(), seed=0)
    T, n, m = len(r.t), len(r.robots), len(r.constraint_labels)
    assert r.info["seen_leader"].shape == (T, n) and r.info["seen_leader"].dtype == bool
    assert r.info["seen_source"].shape == (T, m) and r.info["seen_target"].shape == (T, m)
    # on the paper's line the follower's view of its leader and the leader's view of
    # its follower are the same pair of robots at the same distance
    beyond = r.edge_distances() > 1.62
    lost = ~r.info["seen_source"]
    assert lost.any()
    # a view is lost only where the robots were beyond the range one step before or now
    near = beyond | np.vstack([beyond[:1], beyond[:-1]])
    assert not (lost & ~near).any()
    s = qf.metrics.summary(r)
    assert s["held_views"] == int(sum((~r.info[k]).sum() for k in
                                      ("seen_leader", "seen_source", "seen_target")))
    assert s["out_of_sight_time"] > 0
    back = qf.SimResult.load(r.save(tmp_path / "run.npz"))
    np.testing.assert_array_equal(back.info["seen_source"], r.info["seen_source"])
    # perfect sensing says nothing (every view is fresh)
    perfect = qf.simulate(sc.replace(sensing=None), qf.ClosedFormSwitching())
    assert "seen_source" not in perfect.info
    assert qf.metrics.summary(perfect)["held_views"] == 0


def test_experiment_files_take_the_range_and_the_noise_law():
    text = """
[experiment]
name = "blind"
[scenario]
builtin = "paper_line"
duration = 5.0
[scenario.sensing]
type = "noisy"
noise_std = 0.01
noise_per_metre = 0.02
sensing_range = 2.0
[[controllers]]
name = "closed-form"
"""
    exp = parse_experiment(text, "blind.toml")
    sens = exp.scenario(0).sensing
    assert (sens.noise_std, sens.noise_per_metre, sens.sensing_range) == (0.01, 0.02, 2.0)
    for bad, match in (("sensing_range = -2.0", "scenario.sensing.*sensing_range"),
                       ("sensing_range = nan", "scenario.sensing.*sensing_range"),
                       ("noise_per_metre = -0.01",
                        "scenario.sensing.*noise_per_metre.*negative beyond d = 1 m")):
        key = bad.split(" ")[0]
        broken = "\n".join(bad if line.startswith(key) else line
                           for line in text.splitlines())
        with pytest.raises(qf.errors.ExperimentError, match=f"blind.toml: {match}"):
            parse_experiment(broken, "blind.toml").scenario(0)


# --------------------------------------------------------------------------------------
# who loses sight, and what then happens


def _longest_blind(seen: np.ndarray, dt: float) -> float:
    """Longest stretch [s] over which some view was held, from a (T, k) seen flag."""
    best = 0
    for col in (~seen).T:
        run = 0
        for lost in col:
            run = run + 1 if lost else 0
            best = max(best, run)
    return best * dt


def _blind_run(controller, reach, seed):
    sens = qf.Sensing(noise_std=0.01, noise_per_metre=0.02, sensing_range=reach)
    sc = qf.scenarios.paper_line(stop_duration=20.0, duration=65.0, sensing=sens)
    return qf.simulate(sc, controller, seed=seed)


@pytest.mark.parametrize("seed", range(3))
def test_at_the_papers_2m_nobody_loses_sight(seed):
    """paper_blind's scenario: the 1.6 m constraint keeps every edge well inside 2 m."""
    for label, ctrl in (("closed-form", qf.ClosedFormSwitching()),
                        ("qp-exact", qf.QPSafetyFilter()),
                        ("qp-exact+estimate", qf.QPSafetyFilter(neighbour_motion="estimate"))):
        r = _blind_run(ctrl, 2.0, seed)
        s = qf.metrics.summary(r)
        print(f"\n2 m, seed {seed}, {label}: largest edge {s['max_distance']:.3f} m, "
              f"held views {s['held_views']}")
        assert s["held_views"] == 0 and s["out_of_sight_time"] == 0
        assert s["max_distance"] < 1.8


@pytest.mark.parametrize("seed", range(3))
def test_with_a_range_just_beyond_the_constraint_the_waiting_robot_holds_its_view(seed):
    """Blind beyond 1.62 m: the laws that overshoot 1.62 m lose sight, wait, and recover.

    While R3 is stopped its leader R2 holds R3's last view, taken at the edge of the
    range, so R2 stays CRITICAL or UNSAFE (it waits) until R3 moves back into view;
    the lead reaches its goal and the team its formation. qp-exact, which stays
    inside the critical radius, never loses sight.
    """
    for label, ctrl, loses in (
            ("closed-form", qf.ClosedFormSwitching(), True),
            ("qp-exact", qf.QPSafetyFilter(), False),
            ("qp-exact+estimate", qf.QPSafetyFilter(neighbour_motion="estimate"), True)):
        r = _blind_run(ctrl, 1.62, seed)
        s = qf.metrics.summary(r)
        # present only where a view was held: absent means every view was fresh
        seen = r.info.get("seen_source", np.ones(r.constraint_values.shape, dtype=bool))
        longest = _longest_blind(seen, r.dt)
        target_modes = r.modes[:, r.target][~seen]
        print(f"\n1.62 m, seed {seed}, {label}: held views {s['held_views']}, out of "
              f"sight {s['out_of_sight_time']:.2f} edge-s, longest blind {longest:.2f} s, "
              f"largest edge {s['max_distance']:.3f} m, modes of the blind robot "
              f"{np.bincount(target_modes, minlength=3).tolist()} (SAFE, CRITICAL, UNSAFE); "
              f"lead {s['lead_goal_distance']:.4f} m from its goal, formation error "
              f"{s['final_formation_error']:.4f} m")
        if loses:
            assert s["held_views"] > 0 and longest > 5.0
            assert not (target_modes == qf.Mode.SAFE).any()     # it waits, blind
        else:
            assert s["held_views"] == 0 and s["max_distance"] < 1.62
        assert s["lead_goal_distance"] < 0.01 and s["final_formation_error"] < 0.02
