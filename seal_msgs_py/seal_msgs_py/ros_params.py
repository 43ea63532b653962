"""Config dataclasses as ROS 2 parameters: descriptors, overrides and run-time changes.

:func:`declare_node_config` declares every scalar/list leaf of a config dataclass (dotted
names for nested dataclasses) with the YAML value as default, so ``--ros-args -p name:=value``
overrides the file, and validates the result like the YAML (:mod:`seal_msgs_py.params`).

Each parameter carries a ``ParameterDescriptor`` built from its :func:`~seal_msgs_py.params.param`
metadata, so ``ros2 param describe`` shows it:

* ``description``: the field's doc and unit (``"tick rate [Hz]"``);
* ``additional_constraints``: its rules in words (exclusive bounds, list length, choices) and,
  for a parameter that cannot change while the node runs, how to change it;
* ``floating_point_range`` / ``integer_range`` on scalars: the inclusive range the validation
  accepts (the field's bounds, else +-``MAX_MAGNITUDE``; none where +inf is allowed); rclpy
  refuses a value outside it before anything else sees it;
* ``read_only`` for every parameter the node did not register as live: the node reads it once
  while it is built, so a change could not take effect. rclpy refuses a set of a read-only
  parameter ("Trying to set a read-only parameter: NAME"); GUI tools show it greyed out.

A node makes named fields live by passing ``live={"field.name": callback}``. A run-time set
of live fields (one ``ros2 param set``, or several atomically) is merged into the current
config and validated through the dataclass (bounds, types, cross-field checks); a bad value is
refused with the validation message, a good one calls each affected callback once with the
new config (a callback may raise ValueError to refuse it too) and becomes the current config.
The on-set callback refuses any other field of the config with the reason "NAME cannot change
while the node runs: restart the node with -p NAME:=VALUE" (the second gate, for a descriptor
that was made writable later through ``set_descriptor``); parameters that are not config fields
(``use_sim_time``, a node's own extras) are left to their owners.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult

from .params import (
    _ros_parameterizable,
    accepted_range,
    config_fields,
    config_from_dict,
    field_constraints,
    field_description,
    flatten,
    load_config,
    merge,
    to_dict,
    unflatten,
)


def restart_hint(name: str) -> str:
    """How to change a parameter that is read once at start-up."""
    return f"{name} cannot change while the node runs: restart the node with -p {name}:=VALUE"


def descriptor(name: str, tp, meta: dict, *, read_only: bool) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` of config field ``name`` (type ``tp``, :func:`param` metadata)."""
    d = ParameterDescriptor(name=name, description=field_description(meta), read_only=read_only)
    rules = field_constraints(meta)
    if read_only:
        rules = f"{rules}; {restart_hint(name)}" if rules else restart_hint(name)
    d.additional_constraints = rules
    if tp is float or tp is int:
        rng = accepted_range(meta, is_int=tp is int)
        if rng is not None:
            if tp is int:
                d.integer_range = [IntegerRange(from_value=int(rng[0]), to_value=int(rng[1]), step=0)]
            else:
                d.floating_point_range = [FloatingPointRange(from_value=float(rng[0]), to_value=float(rng[1]), step=0.0)]
    return d


def _plain(value):
    """A parameter value as plain Python (rclpy gives arrays as ``array.array`` or tuples)."""
    return list(value) if isinstance(value, (list, tuple)) or type(value).__name__ == "array" else value


def _as_field(default, value):
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return _plain(value)


def declare_node_config(node, cls, path, node_name: str | None = None,
                        live: Mapping[str, Callable[[Any], None]] | None = None):
    """Declare ``cls``'s fields as ROS parameters of the rclpy ``node`` (defaults from ``path``) and load them.

    Returns the validated config (see the module docstring for descriptors and run-time changes).
    ``live``: dotted field name -> ``callback(new_config)`` for the fields a node applies while it
    runs; a name that is not a declared field is a ValueError. Fields whose values cannot be ROS
    parameters (lists of mappings, empty lists) keep the file's value. A ``-p`` override of the
    wrong ROS type (rclpy refuses it while declaring) or of a bad value is a ValueError naming
    the field; unknown parameter names are refused by :func:`seal_msgs_py.node_runner.run_node`
    once the node has declared all of its parameters.
    """
    live = dict(live or {})
    name = node_name or node.get_name()
    base = load_config(cls, path, node_name=name)
    source = f"{path} (+ ROS parameters)"
    fields = config_fields(cls)
    flat = {k: v for k, v in flatten(to_dict(base)).items() if _ros_parameterizable(v)}
    bad = sorted(set(live) - set(flat))
    if bad:
        raise ValueError(f"{source}: live parameter '{bad[0]}' is not a declared field (declared: {', '.join(sorted(flat))})")
    values = {}
    for key, default in flat.items():
        try:  # no range yet: a bad override gets the validation's message below, not rclpy's
            node.declare_parameter(key, default, ParameterDescriptor(description=field_description(fields.get(key, (Any, {}))[1])))
        except ValueError:
            raise
        except Exception as e:  # noqa: BLE001 - rclpy's InvalidParameterTypeException & co.
            msg = " ".join(str(e).split())
            hint = " (a float needs a decimal point, e.g. 20.0)" if "'INTEGER" in msg and "'DOUBLE" in msg else ""
            raise ValueError(f"{source}: field '{key}': wrong type: {msg}{hint}") from None
        values[key] = _as_field(default, node.get_parameter(key).value)
    cfg = config_from_dict(cls, merge(to_dict(base), unflatten(values)), source)
    for key in flat:
        tp, meta = fields.get(key, (Any, {}))  # (a key inside a dict-typed field has no metadata of its own)
        d = descriptor(key, tp, meta, read_only=key not in live)
        d.type = node.describe_parameter(key).type
        node.set_descriptor(key, d)
    node.add_on_set_parameters_callback(_on_set_callback(cls, flat, live, cfg))
    return cfg


def _on_set_callback(cls, flat: dict, live: Mapping[str, Callable[[Any], None]], cfg):
    """The on-set-parameters callback of :func:`declare_node_config`: a parameter that is no config field
    passes, a change of a field not in ``live`` is refused (restart hint), the others are validated like
    the YAML on the current config and handed to their ``live`` callbacks (once per callback), which may
    refuse them with a ValueError."""
    state = {"cfg": cfg}

    def on_set(parameters) -> SetParametersResult:
        ours = [p for p in parameters if p.name in flat]
        if not ours:
            return SetParametersResult(successful=True)
        frozen = [p.name for p in ours if p.name not in live]
        if frozen:
            return SetParametersResult(successful=False, reason=restart_hint(frozen[0]))
        changes = {p.name: _as_field(flat[p.name], p.value) for p in ours}
        try:
            new = config_from_dict(cls, merge(to_dict(state["cfg"]), unflatten(changes)), "ros2 param set")
            done = []
            for p in ours:
                cb = live[p.name]
                if cb not in done:  # one call per callback (bound methods compare equal)
                    cb(new)
                    done.append(cb)
        except ValueError as e:
            return SetParametersResult(successful=False, reason=" ".join(str(e).split()))
        state["cfg"] = new
        return SetParametersResult(successful=True)

    return on_set

