"""Message converters: round trips on seeded random data (no rclpy.init needed)."""
import numpy as np
import pytest
from seal_msgs_py.types import Command, Disturbance, Obstacle, State, Trajectory

from seal_msgs_py import convert, frames, topics


def random_state(rng, t=12.5):
    q = frames.quat_normalize(rng.normal(size=4))
    return State(p=rng.normal(size=3) * 5, v=rng.normal(size=3) * 3, q=q, w=rng.normal(size=3), t=t)


def test_time_roundtrip():
    for t in [0.0, 1e-9, 1.5, 123456.789012345]:
        assert abs(convert.time_from_msg(convert.time_to_msg(t)) - t) < 1e-9
    assert convert.clock_from_msg(convert.clock_to_msg(3.25)) == 3.25
    with pytest.raises(ValueError):
        convert.time_to_msg(float("nan"))
    with pytest.raises(ValueError):
        convert.time_to_msg(-1.0)


def test_odometry_roundtrip_twist_in_body_frame():
    rng = np.random.default_rng(0)
    for _ in range(50):
        s = random_state(rng)
        m = convert.state_to_odometry(s)
        assert m.header.frame_id == "world" and m.child_frame_id == "base_link"
        # twist is the body-frame velocity
        vb = np.array([m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.linear.z])
        assert np.allclose(frames.quat_rotate(s.q, vb), s.v)
        s2 = convert.odometry_to_state(m)
        assert np.allclose(s2.p, s.p) and np.allclose(s2.v, s.v) and np.allclose(s2.w, s.w)
        assert np.allclose(frames.quat_to_rot(s2.q), frames.quat_to_rot(s.q))
        assert abs(s2.t - s.t) < 1e-9


def test_odometry_quaternion_sign_is_irrelevant():
    rng = np.random.default_rng(1)
    s = random_state(rng)
    m = convert.state_to_odometry(s)
    o = m.pose.pose.orientation
    o.x, o.y, o.z, o.w = -o.x, -o.y, -o.z, -o.w
    s2 = convert.odometry_to_state(m)
    assert np.allclose(s2.v, s.v) and np.allclose(s2.q, frames.quat_normalize(s.q))


def test_odometry_rejects_bad_input():
    rng = np.random.default_rng(2)
    m = convert.state_to_odometry(random_state(rng))
    m.pose.pose.position.x = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        convert.odometry_to_state(m)
    m = convert.state_to_odometry(random_state(rng))
    m.pose.pose.orientation.w, m.pose.pose.orientation.x = 0.0, 0.0
    m.pose.pose.orientation.y, m.pose.pose.orientation.z = 0.0, 0.0
    with pytest.raises(ValueError, match="unit quaternion"):
        convert.odometry_to_state(m)
    m = convert.state_to_odometry(random_state(rng))
    m.header.frame_id = "map"
    with pytest.raises(ValueError, match="frame_id"):
        convert.odometry_to_state(m)
    with pytest.raises(ValueError):
        convert.state_to_odometry(State(p=[np.inf, 0, 0]))


def test_command_roundtrip_and_layout():
    c = Command(thrust=14.2, rates=[0.1, -0.2, 0.3], t=4.0)
    m = convert.command_to_msg(c)
    assert m.twist.linear.z == 14.2 and m.twist.angular.y == -0.2 and m.header.frame_id == "base_link"
    c2 = convert.msg_to_command(m)
    assert c2.thrust == c.thrust and np.allclose(c2.rates, c.rates) and c2.t == 4.0
    m.twist.angular.x = float("inf")
    with pytest.raises(ValueError):
        convert.msg_to_command(m)
    m = convert.command_to_msg(c)
    m.twist.linear.z = -1.0
    with pytest.raises(ValueError, match="negative"):
        convert.msg_to_command(m)


def test_disturbance_roundtrip():
    d = Disturbance(force=[1.0, -2.0, 0.5], force_rate=[0.1, 0.2, -0.3], bound=[0.4, 0.5, 0.6], t=7.0)
    w, rb = convert.disturbance_to_msgs(d)
    d2 = convert.msgs_to_disturbance(w, rb)
    assert np.allclose(d2.force, d.force) and np.allclose(d2.force_rate, d.force_rate) and np.allclose(d2.bound, d.bound)
    only = convert.msgs_to_disturbance(w)
    assert np.allclose(only.force, d.force) and np.all(only.bound == 0)
    rb.header.stamp = convert.time_to_msg(8.0)  # companion of another stamp is ignored
    assert np.all(convert.msgs_to_disturbance(w, rb).force_rate == 0)


def test_point_cloud_roundtrip():
    rng = np.random.default_rng(3)
    pts = rng.uniform(-10, 10, size=(500, 3)).astype(np.float32).astype(float)
    m = convert.points_to_cloud(pts, 1.0)
    assert m.width == 500 and m.point_step == 12 and [f.name for f in m.fields] == ["x", "y", "z"]
    assert np.array_equal(convert.cloud_to_points(m), pts)
    empty = convert.points_to_cloud(np.zeros((0, 3)), 0.0)
    assert convert.cloud_to_points(empty).shape == (0, 3)


def test_obstacles_roundtrip_and_prediction():
    obs = [Obstacle(id=3, position=[1, 2, 1], velocity=[0.5, 0, 0], radius=0.4, height=2.0, t=10.0),
           Obstacle(id=7, position=[-4, 0, 1.5], velocity=[0, -1, 0], radius=0.3, height=3.0, t=10.0)]
    m = convert.obstacles_to_cloud(obs, t=12.0)
    assert [f.name for f in m.fields] == list(convert.OBSTACLE_FIELDS)
    back = convert.cloud_to_obstacles(m)
    assert [o.id for o in back] == [3, 7]
    assert np.allclose(back[0].position, [2.0, 2.0, 1.0]) and back[0].t == 12.0  # predicted to the stamp
    assert np.allclose(back[1].velocity, [0, -1, 0]) and np.isclose(back[1].radius, 0.3) and back[1].height == 3.0
    assert np.allclose(back[0].predict(13.0), [2.5, 2.0, 1.0])


def test_trajectory_message_roundtrip_hermite():
    rng = np.random.default_rng(4)
    kt = 100.0 + np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 1.5, 4))])
    tr = Trajectory.from_hermite(kt, *(rng.normal(size=(5, 3)) for _ in range(3)),
                                 yaw=np.linspace(0, 1, 5), yaw_rate=np.full(5, 1 / (kt[-1] - kt[0])))
    m = convert.trajectory_to_msg(tr, dt=0.05)
    assert convert.time_from_msg(m.header.stamp) == pytest.approx(100.0)
    back = convert.msg_to_trajectory(m)
    q = np.linspace(tr.t0, tr.t_end, 777)
    # time_from_start is quantised to 1 ns, so knots move by <= 0.5 ns: p exact to ~1e-9, v/a a bit less
    for order, tol in ((0, 1e-8), (1, 1e-6), (2, 1e-4)):
        assert np.max(np.abs(back.derivative(q, order) - tr.derivative(q, order))) < tol
    assert np.allclose(back.yaw_at(q), tr.yaw_at(q), atol=1e-6)


def test_trajectory_message_rejected_when_bad():
    tr = Trajectory.hold([0, 0, 1], t0=1.0)
    m = convert.trajectory_to_msg(tr)
    m.points[1].time_from_start = m.points[0].time_from_start
    with pytest.raises(ValueError, match="strictly increasing"):
        convert.msg_to_trajectory(m)
    m = convert.trajectory_to_msg(tr)
    m.points[0].transforms[0].translation.x = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        convert.msg_to_trajectory(m)
    m = convert.trajectory_to_msg(tr)
    m.header.frame_id = "odom"
    with pytest.raises(ValueError, match="frame_id"):
        convert.msg_to_trajectory(m)
    m.header.frame_id = "world"
    m.points = m.points[:1]
    with pytest.raises(ValueError, match=">= 2 points"):
        convert.msg_to_trajectory(m)


def test_trajectory_message_outside_the_plausibility_limits_is_rejected_early():
    tr = Trajectory.hold([0, 0, 1], t0=1.0, duration=2.0)
    m = convert.trajectory_to_msg(tr, dt=0.05)
    pt = m.points[0]
    m.points = [pt] * (convert.TRAJECTORY_MAX_POINTS + 45_000)  # the 50,000-point flood
    with pytest.raises(ValueError, match="more than the 5000"):  # the count is checked before any per-point work
        convert.msg_to_trajectory(m)
    m = convert.trajectory_to_msg(tr, dt=0.05)
    m.points[1].time_from_start.sec = m.points[0].time_from_start.sec
    m.points[1].time_from_start.nanosec = m.points[0].time_from_start.nanosec + 1  # a 1-ns piece
    with pytest.raises(ValueError, match="apart"):
        convert.msg_to_trajectory(m)
    m = convert.trajectory_to_msg(tr, dt=0.05)
    m.points[-1].time_from_start.sec = 10_000
    with pytest.raises(ValueError, match="lasts"):
        convert.msg_to_trajectory(m)
    m = convert.trajectory_to_msg(tr, dt=0.05)
    m.points[3].velocities[0].linear.x = 1e4
    with pytest.raises(ValueError, match="beyond what a quadrotor flies"):
        convert.msg_to_trajectory(m)


def test_goal_pose_and_path():
    m = convert.pose_stamped([1, 2, 3], 5.0, yaw=0.7)
    p, yaw, t = convert.pose_stamped_to_goal(m)
    assert np.allclose(p, [1, 2, 3]) and yaw == pytest.approx(0.7) and t == 5.0
    path = convert.trajectory_to_path(Trajectory.hold([1, 1, 1], 0.0, duration=1.0), dt=0.25)
    assert len(path.poses) == 5


def test_qos_profiles():
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    q = convert.qos_profile(topics.LATCHED)
    assert q.durability == DurabilityPolicy.TRANSIENT_LOCAL and q.reliability == ReliabilityPolicy.RELIABLE
    assert convert.qos_profile(topics.SENSOR).reliability == ReliabilityPolicy.BEST_EFFORT
    for name, (typ, spec, _) in topics.TOPICS.items():
        assert name.startswith("/") and "/msg/" in typ and spec.depth >= 1


def test_message_class_lookup():
    from nav_msgs.msg import Odometry

    assert convert.message_class("nav_msgs/msg/Odometry") is Odometry
    assert convert.message_class("nav_msgs/Odometry") is Odometry
    with pytest.raises(ValueError):
        convert.message_class("nav_msgs/msg/Nope")
    with pytest.raises(ValueError):
        convert.message_class("Odometry")


def test_disturbance_joiner_pairs_by_stamp_in_either_order():
    """Only complete estimates come out (the exhaustive test is in test_msgs_disturbance_joiner.py)."""
    from seal_msgs_py.convert import DisturbanceJoiner, disturbance_to_msgs
    from seal_msgs_py.types import Disturbance

    def pair(t, f):
        return disturbance_to_msgs(Disturbance(force=[f, 0.0, 0.0], force_rate=[0.5 * f, 0.0, 0.0], bound=[f, f, f], t=t))

    j = DisturbanceJoiner()
    assert j.latest() is None and not j.complete
    f1, rb1 = pair(1.0, 1.0)
    assert j.force(f1) is None and j.latest() is None  # the companion is not in yet: nothing to hand out
    d = j.rate_bound(rb1)  # the pair is complete
    assert d.force_rate[0] == 0.5 and d.bound[0] == 1.0 and j.latest() is d and j.complete
    f2, rb2 = pair(1.01, 2.0)
    assert j.rate_bound(rb2) is None  # companion first: no force of that stamp yet
    d = j.force(f2)
    assert d.force[0] == 2.0 and d.force_rate[0] == 1.0 and d.t == pytest.approx(1.01)
    f3, _ = pair(1.02, 3.0)
    assert j.force(f3) is None and j.latest().force[0] == 2.0  # stamp 1.02 incomplete: 1.01 stays in force
    bad, _ = pair(1.03, 4.0)
    bad.wrench.force.x = float("nan")
    with pytest.raises(ValueError):
        j.force(bad)
    assert j.latest().force[0] == 2.0  # a bad message changes nothing
