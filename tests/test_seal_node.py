"""The SealNode base every node derives from (``seal_msgs_py.seal_node``).

* OnceLog: a condition is logged once until cleared, then again; info and warning stay separate;
* every node of the graph (built in-process): ``config`` read-only, ``vehicle_config`` read-only on the
  nodes that model the vehicle and absent on the simulator nodes, every parameter of its own described
  (what ``ros2 param describe`` shows) and read-only unless the node registered it live;
* the ``config`` parameter replaces the package's YAML (a changed value arrives in ``cfg``) and a
  ``vehicle_config`` reaches ``self.vehicle``;
* ``now()`` follows the node clock (simulated time), ``publish_diagnostic`` publishes one status
  with string values and an int or byte level.
"""
from __future__ import annotations

import pytest
from seal_msgs_py.node_log import OnceLog

ROS_OWN = ("use_sim_time", "start_type_description_service")  # rclpy's parameters, not the node's


def test_once_log_says_once_until_cleared():
    warn, info = [], []
    log = OnceLog(warn.append, info.append)
    assert log.say("stale", "no odometry") and not log.say("stale", "no odometry")
    assert log.any("stale", "other") and not log.any("other")
    assert not log.clear("other", "never said")  # not active: nothing logged
    assert log.clear("stale", "odometry fresh again") and not log.any("stale")
    assert log.say("stale", "no odometry again") and log.say("wait", "waiting", warn=False)
    assert warn == ["no odometry", "no odometry again"] and info == ["odometry fresh again", "waiting"]


@pytest.fixture
def ctx(ros_context):
    return ros_context


def _nodes(ctx, extra=()):
    from rclpy.parameter import Parameter
    from seal_controller.controller_node import ControllerNode
    from seal_observer.observer_node import ObserverNode
    from seal_planner.planner_node import PlannerNode
    from seal_sim.map_publisher_node import MapPublisherNode
    from seal_sim.sim_node import SimNode

    quiet = [Parameter("publish_viz", value=False)]
    return {"observer": ObserverNode(context=ctx, parameter_overrides=list(extra)),
            "controller": ControllerNode(context=ctx, parameter_overrides=list(extra)),
            "planner": PlannerNode(context=ctx, parameter_overrides=quiet + list(extra)),
            "sim": SimNode(context=ctx, parameter_overrides=quiet + [Parameter("publish_truth", value=False)]),
            "map_publisher": MapPublisherNode(context=ctx, parameter_overrides=quiet)}


@pytest.mark.ros
def test_every_node_declares_config_and_vehicle_with_descriptors(ctx):
    nodes = _nodes(ctx)
    try:
        for name, node in nodes.items():
            params = [p for p in node._parameters if p not in ROS_OWN and not p.startswith("qos_overrides.")]
            assert "config" in params, name
            assert ("vehicle_config" in params) == (name not in ("sim", "map_publisher")), name
            for p in params:
                d = node.describe_parameter(p)
                assert d.description, f"{name}: parameter {p} has no description"
                live = name == "sim" and p == "real_time_factor"
                assert d.read_only != live, f"{name}: {p} read_only={d.read_only}"
                if d.read_only:
                    assert f"-p {p}:=VALUE" in d.additional_constraints, f"{name}: {p}"
            assert node.config_path.endswith(".yaml") and node.now() >= 0.0
            assert (node.vehicle is None) == (name in ("sim", "map_publisher"))
            assert (node.pub_diag is None) == (name == "planner")  # the planner reports on /seal/planner/state
    finally:
        for node in nodes.values():
            node.destroy_node()


@pytest.mark.ros
def test_config_and_vehicle_parameters_are_used(ctx, tmp_path):
    from rclpy.parameter import Parameter
    from seal_msgs_py.params import package_config
    from seal_observer.core.config import default_config_path
    from seal_observer.observer_node import ObserverNode

    cfg = tmp_path / "observer.yaml"
    text = default_config_path().read_text()
    assert "bandwidth: 6.0 " in text
    cfg.write_text(text.replace("bandwidth: 6.0 ", "bandwidth: 7.5 "))
    veh = tmp_path / "vehicle.yaml"
    vtext = package_config("seal_msgs_py", "vehicle.yaml").read_text()
    assert "radius: 0.25 " in vtext
    veh.write_text(vtext.replace("radius: 0.25 ", "radius: 0.31 "))
    node = ObserverNode(context=ctx, parameter_overrides=[Parameter("config", value=str(cfg)),
                                                          Parameter("vehicle_config", value=str(veh))])
    try:
        assert node.config_path == str(cfg) and node.cfg.bandwidth == 7.5 and node.gpio.lam == 7.5
        assert node.vehicle.radius == pytest.approx(0.31)
    finally:
        node.destroy_node()
    with pytest.raises(ValueError, match="no_such.yaml"):
        ObserverNode(context=ctx, parameter_overrides=[Parameter("config", value=str(tmp_path / "no_such.yaml"))])


@pytest.mark.ros
def test_clock_and_diagnostics(ctx):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock
    from seal_observer.observer_node import ObserverNode

    from seal_msgs_py import convert, topics

    node = ObserverNode(context=ctx, parameter_overrides=[Parameter("use_sim_time", value=True)])
    probe = __import__("rclpy").create_node("seal_node_probe", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(probe)
    got = []
    probe.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, got.append, convert.qos_profile(topics.RELIABLE))
    pub = probe.create_publisher(Clock, topics.CLOCK_TOPIC, convert.qos_profile(topics.CLOCK))
    try:
        for _ in range(200):  # until the clock arrived (discovery)
            pub.publish(convert.clock_to_msg(12.5))
            ex.spin_once(timeout_sec=0.05)
            if node.now() == pytest.approx(12.5):
                break
        assert node.now() == pytest.approx(12.5)
        for _ in range(200):
            node.publish_diagnostic("probe: test", "fine", {"a": 1, "b": 2.5}, level=2, hardware_id="hw")
            ex.spin_once(timeout_sec=0.05)
            mine = [s for d in got for s in d.status if s.name == "probe: test"]
            if mine:
                break
        s = mine[0]
        assert s.level == DiagnosticStatus.ERROR and s.message == "fine" and s.hardware_id == "hw"
        assert [(kv.key, kv.value) for kv in s.values] == [("a", "1"), ("b", "2.5")]
        assert [d for d in got if any(x.name == "probe: test" for x in d.status)][0].header.stamp.sec == 12
    finally:
        ex.shutdown()
        probe.destroy_node()
        node.destroy_node()


@pytest.mark.ros
def test_lifecycle_transitions_build_start_stop_and_destroy(ctx):
    """autostart:=false: the constructor builds nothing; configure builds (no timer, nothing published),
    activate starts the timers and enables the publishers, deactivate stops them, cleanup destroys what
    configure made, and the node configures and activates again."""
    from rclpy.lifecycle import TransitionCallbackReturn
    from rclpy.parameter import Parameter
    from seal_observer.observer_node import ObserverNode

    node = ObserverNode(context=ctx, parameter_overrides=[Parameter("autostart", value=False)])
    try:
        state = lambda: node._state_machine.current_state[1]  # noqa: E731
        n_pubs, n_subs = len(list(node.publishers)), len(list(node.subscriptions))
        assert state() == "unconfigured" and not hasattr(node, "gpio") and not list(node.timers)
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS and state() == "inactive"
        assert node.gpio is not None and not list(node.timers) and not node.active
        assert len(list(node.publishers)) == n_pubs + 2 and len(list(node.subscriptions)) == n_subs + 3
        assert not node.pub_force.is_activated and not node.pub_diag.is_activated
        assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS and state() == "active"
        assert node.active and len(list(node.timers)) == 1 and node.pub_force.is_activated and node.pub_diag.is_activated
        assert node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS and state() == "inactive"
        assert not list(node.timers) and not node.pub_force.is_activated and not node.active
        assert node.trigger_cleanup() == TransitionCallbackReturn.SUCCESS and state() == "unconfigured"
        assert len(list(node.publishers)) == n_pubs and len(list(node.subscriptions)) == n_subs
        node.bring_up()
        assert state() == "active" and len(list(node.timers)) == 1
    finally:
        node.destroy_node()


@pytest.mark.ros
def test_a_failing_configure_is_reported_and_standalone_raises(ctx):
    """A bad scenario fails sim_node's configure: with autostart (standalone) the ValueError reaches
    run_node (exit 2, one line); driven by a manager the node stays unconfigured and says why."""
    from rclpy.lifecycle import TransitionCallbackReturn
    from rclpy.parameter import Parameter
    from seal_sim.sim_node import SimNode

    bad = [Parameter("scenario", value="no_such_scenario")]
    with pytest.raises(ValueError, match="no_such_scenario"):
        SimNode(context=ctx, parameter_overrides=bad)
    node = SimNode(context=ctx, parameter_overrides=bad + [Parameter("autostart", value=False)])
    try:
        assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert node._state_machine.current_state[1] == "unconfigured" and not list(node.timers)
    finally:
        node.destroy_node()


@pytest.mark.ros
def test_a_configure_that_fails_halfway_leaves_nothing_behind(ctx):
    from rclpy.lifecycle import TransitionCallbackReturn
    from seal_msgs_py.managed import ManagedNode
    from std_msgs.msg import String

    from seal_msgs_py import topics

    class Half(ManagedNode):
        fail = True

        def setup(self):
            self.pub = self.publisher(String, "/seal_node_test", topics.RELIABLE)
            self.subscribe(String, "/seal_node_test_in", lambda m: None, topics.RELIABLE)
            if self.fail:
                raise ValueError("bad input halfway")

    node = Half("half_node", context=ctx)
    try:
        n_pub, n_sub = len(list(node.publishers)), len(list(node.subscriptions))
        assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert (len(list(node.publishers)), len(list(node.subscriptions))) == (n_pub, n_sub)
        with pytest.raises(ValueError, match="halfway"):
            node.bring_up()
        node.fail = False
        node.bring_up()
        assert node.active and node.pub.is_activated and len(list(node.publishers)) == n_pub + 1
    finally:
        node.destroy_node()


def test_launcher_passes_autostart_false_and_respawns_with_true():
    import seal_launch
    from seal_sim.core.scenario import load_scenario, scenario_path

    path = str(scenario_path("default"))
    for bridge in (None, "endpoint"):
        cmds = seal_launch.node_commands(path, load_scenario(path), 1.0, True, bridge)
        for k, argv in cmds.items():
            assert ("autostart:=false" in argv) == (k in seal_launch.NODE_NAMES), (k, argv)
            again = seal_launch.respawn_argv(argv)
            assert "autostart:=false" not in again and ("autostart:=true" in again) == (k in seal_launch.NODE_NAMES)


@pytest.mark.ros
def test_launcher_reports_a_node_that_refuses_to_configure(ros_env, tmp_path):
    """The launcher drives the lifecycle: a node whose configure fails (here the simulator, given a scenario
    file that does not exist) ends the run at once with the node's own reason, and every node is stopped."""
    import seal_launch

    s = seal_launch.run(scenario="default", out=str(tmp_path), quiet=True, headless=True, record=False, plot=False,
                        node_params=["sim:scenario:=/nonexistent_scenario.yaml"], startup_timeout=120.0)
    assert not s["success"]
    assert "['sim'] refused to configure" in s["reason"] and "nonexistent_scenario.yaml" in s["reason"], s["reason"]
    assert all(n["exit_code"] is not None for n in s["nodes"].values()), s["nodes"]
