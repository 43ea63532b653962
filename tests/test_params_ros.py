"""declare_node_config on a real rclpy node (in-process): descriptors, overrides, run-time changes.

* describe: every config field has a description with its unit, the accepted range on scalars
  (exclusive bounds and the +-1e6 cap included), read-only unless registered live, and the
  restart hint in its constraints;
* a ``-p`` override (parameter_overrides) is validated like the YAML, with the field named;
* at run time: an out-of-range value is refused by the descriptor's range, a non-live field is
  refused (read-only; and the on-set callback's restart reason once it is made writable), a live
  field is validated through the dataclass (cross-field check too) and applied through its
  callback once; a parameter that is not a config field is left alone;
* the same through the node's parameter services (what ``ros2 param describe/set`` call);
* sim_node's live ``real_time_factor`` re-paces the simulator; its other parameters stay read-only.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import pytest
import rclpy
import rclpy.node
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.parameter import Parameter
from seal_launch import free_domain
from seal_msgs_py.params import declare_node_config, param

pytestmark = pytest.mark.ros


@dataclass(kw_only=True)
class Inner:
    gain: float = param(1.0, unit="N/m", gt=0.0, hi=10.0, doc="spring gain")


@dataclass(kw_only=True)
class Cfg:
    rate: float = param(100.0, unit="Hz", gt=0.0, hi=1000.0, doc="tick rate")
    count: int = param(3, lo=1, hi=50, doc="samples per tick")
    mode: str = param("a", choices=("a", "b"), doc="mode")
    weights: list[float] = param([1.0, 1.0, 1.0], length=3, lo=0.0, doc="axis weights")
    horizon: float = param(math.inf, unit="s", gt=0.0, allow_inf=True, doc="how far ahead")
    offset: float = param(0.0, unit="m", doc="unbounded but for the magnitude cap")
    inner: Inner = field(default_factory=Inner)
    table: dict = param({"k": 1.0}, doc="free mapping (its keys have no metadata)")

    def __post_init__(self):
        if self.count > self.rate:
            raise ValueError(f"count {self.count} must not exceed rate {self.rate}")


YAML = """/cfg_node:
  ros__parameters:
    rate: 20.0
    count: 3
    inner:
      gain: 2.0
"""


@pytest.fixture
def ctx(ros_context):
    return ros_context


def make_node(ctx, tmp_path, overrides=(), live=None):
    f = tmp_path / "cfg.yaml"
    f.write_text(YAML)
    node = rclpy.node.Node("cfg_node", context=ctx, parameter_overrides=list(overrides))
    applied = []
    live = live if live is not None else {"inner.gain": applied.append, "count": applied.append}
    node.cfg = declare_node_config(node, Cfg, f, live=live)
    return node, applied


def test_describe_shows_unit_range_and_read_only(ctx, tmp_path):
    node, _ = make_node(ctx, tmp_path)
    try:
        d = node.describe_parameter("rate")
        assert d.description == "tick rate [Hz]" and d.read_only
        r = d.floating_point_range[0]
        assert (r.from_value, r.to_value) == (0.0, 1000.0)
        assert "> 0 Hz" in d.additional_constraints and "restart the node with -p rate:=" in d.additional_constraints
        c = node.describe_parameter("count")
        assert not c.read_only and (c.integer_range[0].from_value, c.integer_range[0].to_value) == (1, 50)
        assert "restart" not in c.additional_constraints
        g = node.describe_parameter("inner.gain")
        assert g.description == "spring gain [N/m]" and g.floating_point_range[0].to_value == 10.0
        assert node.describe_parameter("mode").additional_constraints.startswith("one of ['a', 'b']")
        assert not node.describe_parameter("horizon").floating_point_range  # +inf allowed: no range
        o = node.describe_parameter("offset").floating_point_range[0]
        assert (o.from_value, o.to_value) == (-1e6, 1e6)
        assert "list of 3" in node.describe_parameter("weights").additional_constraints
        assert node.describe_parameter("table.k").read_only and node.cfg.table == {"k": 1.0}
        assert node.cfg.rate == 20.0 and node.cfg.inner.gain == 2.0
    finally:
        node.destroy_node()


def test_override_is_validated_like_the_yaml(ctx, tmp_path):
    node, _ = make_node(ctx, tmp_path, [Parameter("inner.gain", value=4.5)])
    assert node.cfg.inner.gain == 4.5
    node.destroy_node()
    with pytest.raises(ValueError, match=r"field 'inner.gain': 11.0 N/m is above the maximum 10.0"):
        make_node(ctx, tmp_path, [Parameter("inner.gain", value=11.0)])
    with pytest.raises(ValueError, match="live parameter 'nope'"):
        make_node(ctx, tmp_path, live={"nope": print})


def test_run_time_sets(ctx, tmp_path):
    node, applied = make_node(ctx, tmp_path)
    try:
        r = node.set_parameters([Parameter("inner.gain", value=50.0)])[0]  # outside the descriptor's range
        assert not r.successful and "out of range" in r.reason and node.cfg.inner.gain == 2.0
        r = node.set_parameters([Parameter("inner.gain", value=0.0)])[0]  # the exclusive bound: the dataclass
        assert not r.successful and "inner.gain" in r.reason and "must be > 0.0" in r.reason
        r = node.set_parameters([Parameter("rate", value=50.0)])[0]  # not live: read-only
        assert not r.successful and "rate" in r.reason and node.get_parameter("rate").value == 20.0
        r = node.set_parameters([Parameter("count", value=30)])[0]  # live, in range, but count > rate
        assert not r.successful and "count 30 must not exceed rate 20.0" in r.reason
        assert applied == [] and node.get_parameter("count").value == 3
        r = node.set_parameters([Parameter("inner.gain", value=3.5)])[0]
        assert r.successful and node.get_parameter("inner.gain").value == 3.5
        assert len(applied) == 1 and applied[0].inner.gain == 3.5 and applied[0].rate == 20.0
        r = node.set_parameters_atomically([Parameter("count", value=7), Parameter("inner.gain", value=1.5)])
        assert r.successful and len(applied) == 2  # one callback (the same one for both), called once
        assert (applied[1].count, applied[1].inner.gain) == (7, 1.5)
        r = node.set_parameters_atomically([Parameter("count", value=8), Parameter("mode", value="b")])
        assert not r.successful and "read-only parameter: mode" in r.reason
        assert node.get_parameter("count").value == 7  # atomic: nothing applied
        node.declare_parameter("extra", 1.0)  # not a config field: not ours to refuse
        assert node.set_parameters([Parameter("extra", value=2.0)])[0].successful
        # the on-set callback is the second gate: a field made writable later still cannot change
        d = ParameterDescriptor(type=Parameter.Type.DOUBLE.value, description="tick rate [Hz]")
        node._descriptors["rate"] = d
        r = node.set_parameters([Parameter("rate", value=50.0)])[0]
        assert not r.successful and r.reason == "rate cannot change while the node runs: restart the node with -p rate:=VALUE"
    finally:
        node.destroy_node()


def test_through_the_parameter_services(ctx, tmp_path):
    """What ``ros2 param describe`` / ``ros2 param set`` call: the node's parameter services."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter_client import AsyncParameterClient

    node, applied = make_node(ctx, tmp_path)
    client_node = rclpy.node.Node("cfg_client", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(client_node)
    try:
        client = AsyncParameterClient(client_node, "cfg_node")
        assert client.wait_for_services(timeout_sec=30.0)

        def call(future):
            ex.spin_until_future_complete(future, timeout_sec=30.0)
            assert future.done()
            return future.result()

        described = call(client.describe_parameters(["rate", "inner.gain"])).descriptors
        assert described[0].description == "tick rate [Hz]" and described[0].read_only
        assert described[1].floating_point_range[0].to_value == 10.0
        results = call(client.set_parameters([Parameter("rate", value=30.0)])).results
        assert not results[0].successful and "rate" in results[0].reason
        results = call(client.set_parameters([Parameter("inner.gain", value=6.0)])).results
        assert results[0].successful and applied[-1].inner.gain == 6.0
    finally:
        ex.shutdown()
        client_node.destroy_node()
        node.destroy_node()


def test_sim_node_real_time_factor_is_live():
    """sim_node registers real_time_factor as live: a set re-paces the simulator; other fields stay read-only."""
    from seal_sim.sim_node import SimNode

    rclpy.init(domain_id=free_domain(),  # SimNode() uses the default context
               args=["--ros-args", "-p", "publish_viz:=false", "-p", "publish_truth:=false"])
    try:
        node = SimNode()
        try:
            assert node.pacer.rtf == 1.0 and not node.describe_parameter("real_time_factor").read_only
            r = node.set_parameters([Parameter("real_time_factor", value=4.0)])[0]
            assert r.successful and node.pacer.rtf == 4.0 and node.cfg.real_time_factor == 4.0
            assert node.pacer.sim_t0 == node.sim.t  # re-anchored at the present
            r = node.set_parameters([Parameter("real_time_factor", value=0.0)])[0]
            assert not r.successful and node.pacer.rtf == 4.0
            r = node.set_parameters([Parameter("odom_rate", value=50.0)])[0]
            assert not r.successful and "odom_rate" in r.reason and node.cfg.odom_rate == 100.0
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
