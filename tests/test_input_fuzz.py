"""Property-based fuzzing (hypothesis) of the YAML loader, the message converters and the core
entry points: every input either gives a valid, finite result or a ValueError (never another
exception, never NaN out). Deterministic (derandomize, no example database) and bounded in
examples so CI stays fast and repeatable; deadline=None so a busy machine does not fail it."""
import math

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from seal_msgs_py.params import config_from_dict, parse_yaml, to_dict
from seal_msgs_py.types import Disturbance, Obstacle, State, Trajectory

from seal_msgs_py import convert

FUZZ = settings(max_examples=150, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

# numbers a user or a network could send: ordinary, tiny, huge, integral, non-finite
NUMBERS = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-10, 10), st.integers(-10 ** 30, 10 ** 30),
                    st.sampled_from([0, 1, -1, 0.5, 1e-9, 1e308, -1e308, 10 ** 400, float("nan"), float("inf")]))
SCALARS = st.one_of(NUMBERS, st.booleans(), st.none(), st.text(max_size=8))
VALUES = st.recursive(SCALARS, lambda c: st.one_of(st.lists(c, max_size=4), st.dictionaries(st.text(max_size=6), c, max_size=3)),
                      max_leaves=12)


def finite_leaves(x, path="") -> None:
    """Assert every number in a nested structure (dataclass dicts, lists, arrays) is finite."""
    if isinstance(x, dict):
        for k, v in x.items():
            finite_leaves(v, f"{path}.{k}")
    elif isinstance(x, (list, tuple)):
        for i, v in enumerate(x):
            finite_leaves(v, f"{path}[{i}]")
    elif isinstance(x, np.ndarray):
        assert np.all(np.isfinite(x)), path
    elif isinstance(x, float):
        assert math.isfinite(x) or x == math.inf, path  # +inf only where a field allows "no limit"


# ------------------------------------------------------------------ the YAML loader
@FUZZ
@given(st.binary(max_size=200))
def test_parse_yaml_any_bytes(data):
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        return  # read_text_file's job (tested in test_input_validation.py)
    try:
        parse_yaml(text, "fuzz.yaml")
    except ValueError as e:
        assert str(e).startswith("fuzz.yaml: ") and "\n" not in str(e)


@FUZZ
@given(st.text(alphabet="ab:-[]{}&*!<> \n\t'\"#|,?0.e", max_size=80))
def test_parse_yaml_structural_text(text):
    try:
        parse_yaml(text, "fuzz.yaml")
    except ValueError as e:
        assert str(e).startswith("fuzz.yaml: ")


PLANNER_KEYS = ["d_s", "v_max", "a_max", "lambda_s", "max_pieces", "map_min", "map_max", "map_resolution", "update_rate",
                "astar.horizon", "astar.max_expansions", "replan.period", "reachable_set.q0", "frs", "time_map", "bogus"]


@FUZZ
@given(st.dictionaries(st.sampled_from(PLANNER_KEYS), VALUES, max_size=5))
def test_planner_config_from_any_values(over):
    from seal_msgs_py.params import merge, unflatten
    from seal_planner.core.config import PlannerConfig, load_planner_config

    base = to_dict(load_planner_config())
    try:
        cfg = config_from_dict(PlannerConfig, merge(base, unflatten(over)), "fuzz")
    except ValueError as e:
        assert str(e).startswith("fuzz: ")
        return
    finite_leaves(to_dict(cfg))


SCENARIO_KEYS = ["seed", "time_limit", "dt", "map.min", "map.max", "start.position", "start.velocity", "start.yaw", "goals",
                 "goal_tolerance", "wind.mean", "wind.sigma2", "wind.tau", "wind.model", "obstacles.moving",
                 "obstacles.random", "plant_overrides", "vehicle", "stop_on_collision"]
MOVING = st.fixed_dictionaries({"waypoints": st.just([[5.0, -2.0], [5.0, 2.0]]), "speed": NUMBERS, "radius": NUMBERS},
                               optional={"phase": NUMBERS, "z_max": NUMBERS, "id": NUMBERS})
RANDOM = st.fixed_dictionaries({"region_min": st.just([2.0, -4.0]), "region_max": st.just([18.0, 4.0])},
                               optional={"density": NUMBERS, "max_tries": st.sampled_from([1, 10, 10 ** 12, 1e12, -1, 0.5]),
                                         "radius": st.lists(NUMBERS, max_size=3), "seed": NUMBERS})


@settings(FUZZ, max_examples=80)
@given(st.dictionaries(st.sampled_from(SCENARIO_KEYS), VALUES, max_size=3),
       st.lists(MOVING, max_size=1), st.one_of(st.none(), RANDOM))
def test_scenario_from_any_overrides(over, moving, rnd):
    from seal_sim.core.scenario import load_scenario

    if moving:
        over["obstacles.moving"] = moving
    if rnd is not None:
        over["obstacles.random"] = rnd
    try:
        sc = load_scenario("default", overrides=over)
    except ValueError as e:
        assert "default.yaml" in str(e)
        return
    finite_leaves(to_dict(sc))
    lo, hi = sc.bounds
    assert np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))


@FUZZ
@given(VALUES)
def test_scenario_yaml_of_any_structure(tmp_path_factory, data):
    from seal_sim.core.scenario import load_scenario

    p = tmp_path_factory.mktemp("sc") / "fuzz.yaml"
    try:
        p.write_text(yaml.safe_dump(data))
    except (yaml.YAMLError, UnicodeEncodeError):
        return
    try:
        load_scenario(p)
    except ValueError as e:
        assert "fuzz.yaml" in str(e)


# ------------------------------------------------------------------ message converters
FLOATS = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-100, 100),
                   st.sampled_from([0.0, 1.0, 1e308, -1e308, 1e-320]), st.floats(1e300, 1.79e308).map(lambda x: x * (-1) ** int(x % 2)))
STAMP = st.tuples(st.integers(0, 2 ** 31 - 1), st.integers(0, 999_999_999))
FRAMES = st.sampled_from(["world", "", "base_link", "map"])
# quaternions: mostly unit ones (so the converter gets past its norm check), some arbitrary
QUATS = st.one_of(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 0.1)
                  .map(lambda q: [float(x) for x in np.asarray(q) / np.linalg.norm(q)]),
                  st.lists(FLOATS, min_size=4, max_size=4))


def _msg(cls, stamp, frame="world"):
    """An empty message of ``cls`` with its header stamp (sec, nanosec) and frame id set."""
    m = cls()
    m.header.stamp.sec, m.header.stamp.nanosec = stamp
    m.header.frame_id = frame
    return m


@FUZZ
@given(st.lists(FLOATS, min_size=9, max_size=9), QUATS, STAMP, FRAMES)
def test_odometry_to_state(vals, q, stamp, frame):
    from nav_msgs.msg import Odometry

    m = _msg(Odometry, stamp, frame)
    p, o, tl, ta = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist.linear, m.twist.twist.angular
    p.x, p.y, p.z, tl.x, tl.y, tl.z, ta.x, ta.y, ta.z = vals
    o.x, o.y, o.z, o.w = q
    try:
        s = convert.odometry_to_state(m)
    except ValueError:
        return
    assert s.is_finite(), s
    convert.state_to_odometry(s)  # what came in can go out


@FUZZ
@given(st.lists(FLOATS, min_size=4, max_size=4), STAMP, FRAMES)
def test_msg_to_command(vals, stamp, frame):
    from geometry_msgs.msg import TwistStamped

    m = _msg(TwistStamped, stamp, frame)
    m.twist.linear.z, m.twist.angular.x, m.twist.angular.y, m.twist.angular.z = vals
    try:
        c = convert.msg_to_command(m)
    except ValueError:
        return
    assert c.is_finite() and c.thrust >= 0


@FUZZ
@given(st.lists(FLOATS, min_size=3, max_size=3), QUATS, STAMP, FRAMES)
def test_goal_pose(vals, q, stamp, frame):
    from geometry_msgs.msg import PoseStamped

    m = _msg(PoseStamped, stamp, frame)
    p, o = m.pose.position, m.pose.orientation
    p.x, p.y, p.z = vals
    o.x, o.y, o.z, o.w = q
    try:
        pos, yaw, t = convert.pose_stamped_to_goal(m)
    except ValueError:
        return
    assert np.all(np.isfinite(pos)) and math.isfinite(yaw) and math.isfinite(t)


@FUZZ
@given(st.lists(st.tuples(st.sampled_from(["f", "rb"]), st.integers(0, 5), st.lists(FLOATS, min_size=6, max_size=6), FRAMES),
                max_size=12))
def test_disturbance_joiner_any_messages(msgs):
    from geometry_msgs.msg import WrenchStamped

    j = convert.DisturbanceJoiner()
    for kind, k, vals, frame in msgs:
        m = _msg(WrenchStamped, (k, 0), frame)
        f, tq = m.wrench.force, m.wrench.torque
        f.x, f.y, f.z, tq.x, tq.y, tq.z = vals
        try:
            (j.force if kind == "f" else j.rate_bound)(m)
        except ValueError:
            pass
        d = j.latest()
        if d is not None:
            assert d.is_finite() and np.all(d.bound >= 0)


@FUZZ
@given(st.binary(max_size=120), st.integers(0, 6), st.integers(0, 40), st.booleans(),
       st.lists(st.tuples(st.sampled_from(["x", "y", "z", "vx", "vy", "vz", "radius", "height", "id", "q"]),
                          st.integers(0, 40), st.sampled_from([1, 2, 5, 6, 7, 8, 9])), max_size=10))
def test_point_clouds_of_any_layout(data, width, step, bigendian, fields):
    from sensor_msgs.msg import PointCloud2, PointField

    m = PointCloud2()
    m.header.frame_id = "world"
    m.height, m.width, m.point_step, m.row_step, m.is_bigendian = 1, width, step, step * width, bigendian
    m.fields = [PointField(name=n, offset=o, datatype=d, count=1) for n, o, d in fields]
    m.data = data
    for fn in (convert.cloud_to_points, convert.cloud_to_obstacles):
        try:
            out = fn(m)
        except ValueError:
            continue
        if fn is convert.cloud_to_points:
            assert out.ndim == 2 and np.all(np.isfinite(out))
        else:
            assert all(o.is_finite() for o in out)


@FUZZ
@given(st.lists(st.tuples(st.integers(0, 3), st.integers(0, 999_999_999), st.lists(FLOATS, min_size=10, max_size=10)),
                min_size=0, max_size=6), STAMP)
def test_msg_to_trajectory(points, stamp):
    from geometry_msgs.msg import Transform, Twist
    from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

    m = _msg(MultiDOFJointTrajectory, stamp)
    for sec, ns, v in points:
        pt = MultiDOFJointTrajectoryPoint()
        tr = Transform()
        tr.translation.x, tr.translation.y, tr.translation.z = v[0:3]
        tr.rotation.z, tr.rotation.w = v[3], v[4]
        tw = Twist()
        tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.z = v[5:9]
        acc = Twist()
        acc.linear.x = v[9]
        pt.transforms, pt.velocities, pt.accelerations = [tr], [tw], [acc]
        pt.time_from_start.sec, pt.time_from_start.nanosec = sec, ns
        m.points.append(pt)
    try:
        traj = convert.msg_to_trajectory(m)
    except ValueError:
        return
    (P, V, A), (Y, YR) = traj.sample(np.linspace(traj.t0, traj.t_end, 7), orders=(0, 1, 2), yaw_orders=(0, 1))
    for x in (P, V, A, Y, YR):
        assert np.all(np.isfinite(x))


# ------------------------------------------------------------------ core entry points
@FUZZ
@given(st.lists(FLOATS, min_size=13, max_size=13), FLOATS)
def test_types_constructors(vals, t):
    for make in (lambda: State(p=vals[0:3], v=vals[3:6], q=vals[6:10], w=vals[10:13], t=t),
                 lambda: Disturbance(force=vals[0:3], force_rate=vals[3:6], bound=vals[6:9], t=t),
                 lambda: Obstacle(id=1, position=vals[0:3], velocity=vals[3:6], radius=vals[6], height=vals[7], t=t)):
        try:
            x = make()
        except ValueError:
            continue
        try:
            x.check_finite()
        except ValueError:
            assert not x.is_finite()


@FUZZ
@given(st.lists(FLOATS, min_size=3, max_size=3), st.one_of(FLOATS, st.none(), st.text(max_size=3),
                                                            st.lists(FLOATS, max_size=3)))
def test_trajectory_sample_any_time(p, t):
    try:
        tr = Trajectory.hold(p, 1.0, duration=2.0)
    except ValueError:
        return
    try:
        (pos, *_), (yaw, _) = tr.sample(t)
    except ValueError:
        return
    assert np.all(np.isfinite(pos)) and np.all(np.isfinite(yaw))


@pytest.fixture(scope="module")
def gpio():
    from seal_msgs_py.vehicle import load_vehicle
    from seal_observer.core.config import load_observer_config
    from seal_observer.core.gpio import Gpio

    return Gpio(load_observer_config(), load_vehicle())


@FUZZ
@given(st.lists(st.tuples(FLOATS, st.lists(FLOATS, min_size=3, max_size=3), st.lists(FLOATS, min_size=3, max_size=3),
                          st.one_of(FLOATS, st.none())), min_size=1, max_size=8))
def test_gpio_any_samples(gpio, samples):
    from seal_msgs_py.frames import euler_to_rot

    gpio.reset() if hasattr(gpio, "reset") else None
    for k, (dt, v, eul, thrust) in enumerate(samples):
        try:
            R = euler_to_rot(eul) if np.all(np.isfinite(eul)) else np.full((3, 3), np.nan)
            gpio.update(0.01 * (k + 1) + (dt if math.isfinite(dt) and abs(dt) < 1 else 0.0), v, R, thrust)
        except ValueError:
            pass
        d = gpio.disturbance()
        assert d.is_finite()


@pytest.fixture(scope="module")
def nmpc():
    from seal_controller.core.nmpc import Nmpc, load_nmpc_config
    from seal_msgs_py.vehicle import load_vehicle

    return Nmpc(load_nmpc_config(), load_vehicle())


@settings(FUZZ, max_examples=60)
@given(st.lists(FLOATS, min_size=9, max_size=9), st.one_of(st.none(), st.lists(FLOATS, min_size=6, max_size=6)), FLOATS)
def test_nmpc_any_state_and_disturbance(nmpc, x, dist, t):
    tr = Trajectory.hold([0.0, 0.0, 1.0], 0.0, duration=5.0)
    try:
        s = State.from_euler(x[0:3], x[3:6], x[6:9])
        d = None if dist is None else Disturbance(force=dist[0:3], force_rate=dist[3:6])
    except ValueError:
        return
    try:
        cmd = nmpc.solve(s, tr, t, d)
    except ValueError:
        return
    assert cmd.is_finite()


@pytest.fixture(scope="module")
def simulator():
    from seal_sim.core.scenario import load_scenario
    from seal_sim.core.simulator import Simulator

    return Simulator(load_scenario("default"), seed=0)


@settings(FUZZ, max_examples=60)
@given(st.lists(st.tuples(FLOATS, st.lists(FLOATS, min_size=3, max_size=3), FLOATS), min_size=1, max_size=4))
def test_simulator_step_any_command_and_dt(simulator, cmds):
    from seal_msgs_py.types import Command

    simulator.reset()
    for thrust, rates, dt in cmds:
        try:
            s = simulator.step(Command(thrust=thrust, rates=rates), dt)
        except ValueError:
            continue
        assert s.is_finite() and simulator.true_state.is_finite()
