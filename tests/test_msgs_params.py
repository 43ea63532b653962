"""Config loading and validation (seal_msgs_py.params)."""
from dataclasses import dataclass

import pytest
from seal_msgs_py.params import config_from_dict, declare_node_config, load_config, param, to_dict


@dataclass(kw_only=True)
class Inner:
    gain: float = param(2.0, unit="1/s", gt=0.0)


@dataclass(kw_only=True)
class Cfg:
    rate: float = param(unit="Hz", gt=0.0, hi=1000.0)
    count: int = param(3, lo=1)
    enabled: bool = param(True)
    mode: str = param("rti", choices=("rti", "converged"))
    weights: list[float] = param([1.0, 1.0, 1.0], length=3, lo=0.0)
    inner: Inner = param(default=None)

    def __post_init__(self):
        if self.inner is None:
            self.inner = Inner()


def write(tmp_path, text, name="cfg.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


GOOD = "/my_node:\n  ros__parameters:\n    rate: 100.0\n    count: 2\n    inner:\n      gain: 5\n"


def test_good_file(tmp_path):
    c = load_config(Cfg, write(tmp_path, GOOD), node_name="my_node")
    assert c.rate == 100.0 and c.count == 2 and c.inner.gain == 5.0 and isinstance(c.inner.gain, float)
    assert c.weights == [1.0, 1.0, 1.0]
    c2 = load_config(Cfg, write(tmp_path, GOOD), overrides={"inner.gain": 7.0, "count": 9})
    assert c2.inner.gain == 7.0 and c2.count == 9


def test_wildcard_and_plain_sections(tmp_path):
    p = write(tmp_path, "/**:\n  ros__parameters:\n    rate: 50\n")
    assert load_config(Cfg, p, node_name="anything").rate == 50.0
    assert load_config(Cfg, write(tmp_path, "rate: 20\n", "plain.yaml"), section=None).rate == 20.0


@pytest.mark.parametrize(
    "body, match",
    [
        ("    count: 2\n", r"field 'rate': missing required key \[Hz\]"),
        ("    rate: 1.0\n    rtae: 3\n", r"field 'rtae': unknown key"),
        ("    rate: 1.0\n    inner:\n      gian: 1\n", r"field 'inner.gian': unknown key"),
        ("    rate: fast\n", r"field 'rate': expected a number"),
        ("    rate: true\n", r"field 'rate': expected a number"),
        ("    rate: .nan\n", r"field 'rate': NaN"),
        ("    rate: .inf\n", r"field 'rate': Inf"),
        ("    rate: -1.0\n", r"field 'rate': .* must be > 0"),
        ("    rate: 5000.0\n", r"field 'rate': .*above the maximum"),
        ("    rate: 1.0\n    count: 2.5\n", r"field 'count': expected an integer"),
        ("    rate: 1.0\n    enabled: 1\n", r"field 'enabled': expected true/false"),
        ("    rate: 1.0\n    mode: fast\n", r"field 'mode': 'fast' is not one of"),
        ("    rate: 1.0\n    weights: [1.0, 2.0]\n", r"field 'weights': expected a list of 3"),
        ("    rate: 1.0\n    weights: [1.0, -2.0, 1.0]\n", r"field 'weights\[1\]': .*below the minimum"),
        ("    rate: 1.0\n    inner:\n      gain: .nan\n", r"field 'inner.gain': NaN"),
    ],
)
def test_each_bad_case_names_file_and_field(tmp_path, body, match):
    p = write(tmp_path, "/my_node:\n  ros__parameters:\n" + body)
    with pytest.raises(ValueError, match=match) as e:
        load_config(Cfg, p, node_name="my_node")
    assert str(p) in str(e.value)


def test_malformed_yaml_and_layout(tmp_path):
    with pytest.raises(ValueError, match="malformed YAML"):
        load_config(Cfg, write(tmp_path, "/my_node:\n  ros__parameters:\n    rate: [1, 2\n"))
    with pytest.raises(ValueError, match="no section for node 'other'"):
        load_config(Cfg, write(tmp_path, GOOD), node_name="other")
    with pytest.raises(ValueError, match="ros__parameters"):
        load_config(Cfg, write(tmp_path, "/my_node:\n  rate: 1\n"))
    with pytest.raises(ValueError, match="cannot read"):
        load_config(Cfg, tmp_path / "missing.yaml")


class FakeNode:
    """The rclpy.Node methods declare_node_config uses, with ROS overrides (tests/test_params_ros.py uses rclpy)."""

    def __init__(self, overrides):
        self.overrides, self.declared, self.descriptors, self.callbacks = overrides, {}, {}, []

    def get_name(self):
        return "my_node"

    def declare_parameter(self, name, value, descriptor=None):
        self.declared[name] = self.overrides.get(name, value)

    def describe_parameter(self, name):
        class D:
            type = 0

        return D

    def set_descriptor(self, name, descriptor):
        self.descriptors[name] = descriptor

    def add_on_set_parameters_callback(self, cb):
        self.callbacks.append(cb)

    def get_parameter(self, name):
        class P:
            value = self.declared[name]

        return P


def test_ros_parameters_override_yaml(tmp_path):
    node = FakeNode({"inner.gain": 9, "weights": [0.5, 0.5, 0.5]})
    c = declare_node_config(node, Cfg, write(tmp_path, GOOD))
    assert c.inner.gain == 9.0 and c.weights == [0.5, 0.5, 0.5] and c.rate == 100.0
    assert set(node.declared) == set(k for k in ("rate", "count", "enabled", "mode", "weights", "inner.gain"))
    with pytest.raises(ValueError, match="inner.gain"):
        declare_node_config(FakeNode({"inner.gain": -1.0}), Cfg, write(tmp_path, GOOD))
    assert to_dict(c)["inner"] == {"gain": 9.0}


def test_config_from_dict_rejects_non_mapping():
    with pytest.raises(ValueError, match="expected a mapping"):
        config_from_dict(Cfg, [1, 2])
