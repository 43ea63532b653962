"""``SealNode``: what every SEAL-py ROS 2 node shares (configuration, lifecycle, clock, bounded logging, diagnostics).

A node subclasses :class:`SealNode` and passes its config dataclass and its package's default
YAML; the base then gives it

* **parameters** ``config`` (a YAML path in the ROS 2 parameter layout; empty = the package's file)
  and, for the nodes that model the vehicle, ``vehicle_config`` (the vehicle YAML; empty =
  ``seal_msgs_py/config/vehicle.yaml``), both read once at start (read-only); every field of the
  config dataclass as a ROS parameter with its descriptor and on-set rules
  (:func:`seal_msgs_py.ros_params.declare_node_config`): ``self.cfg``, ``self.vehicle``
  (:class:`seal_msgs_py.vehicle.VehicleParams` or None);
* **clock** :meth:`now`: node-clock time [s] (simulated time with ``use_sim_time``);
* **bounded logging**: :meth:`warn_once` / :meth:`info_once` / :meth:`clear` (a condition logged
  once until it is gone, :class:`~seal_msgs_py.node_log.OnceLog`), :meth:`reject` (rejected input,
  rate-limited with counts, :class:`~seal_msgs_py.node_log.RejectLog`; flushed from the node's
  timer by :meth:`flush_rejects`) and :meth:`log` (a level chosen at run time, one call site per
  severity);
* **diagnostics** :meth:`publish_diagnostic`: one ``diagnostic_msgs/DiagnosticStatus`` on
  ``/diagnostics``;
* **warm-up**: the class attribute ``WARM`` names the packages whose numba kernels the node calls;
  ``configure`` compiles or loads them (:func:`seal_msgs_py.warmup.warm_up_packages`) before
  ``setup`` builds anything, so no callback ever compiles;
* **lifecycle** (:class:`seal_msgs_py.managed.ManagedNode`, an ``rclpy.lifecycle`` node): the
  constructor only declares and validates the parameters (a bad value fails there, exit code 2
  under ``run_node``); ``configure`` warms the kernels up and calls the node's ``setup`` (its core,
  publishers, subscriptions, services); ``activate`` enables the publishers and calls ``start``
  (timers, threads, first messages); ``deactivate``, ``cleanup`` and ``shutdown`` undo them.

**Standalone or managed: the** ``autostart`` **parameter** (bool, default ``true``, read-only). With
``true`` the node configures and activates itself in its constructor, so ``ros2 run <pkg> <node>``
alone flies as an unmanaged node would (a failing ``configure`` ends the node with its error).
The launcher (``scripts/seal_launch.py``) passes ``autostart:=false`` and drives the transitions
itself: it configures every node at once (the warm-ups run in parallel), activates the flight stack,
then the simulator or the bridge, and waits for each node to report ``active``; a node it respawns
starts with ``autostart:=true``, so it comes back without the launcher's help. ``ros2 lifecycle set
/controller_node configure`` etc. drive a node started with ``autostart:=false`` by hand.

The simulator nodes (``sim_node``, ``map_publisher_node``) take no ``vehicle_config``: their
vehicle is the scenario's plant file (``seal_sim`` models its plant independently of the flight
stack's nominal vehicle).
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor

from . import convert, topics
from .managed import ManagedNode
from .node_log import OnceLog, RejectLog
from .node_runner import check_declared
from .ros_params import declare_node_config, restart_hint
from .vehicle import load_vehicle

VEHICLE_PARAM = "vehicle_config"


class SealNode(ManagedNode):
    """Base of every SEAL-py node (see the module docstring).

    Parameters
    ----------
    name : str
        The node name (also the section of the YAML files it reads).
    config_cls : type
        The node's config dataclass.
    default_config : str or Path
        Its YAML when the ``config`` parameter is empty.
    live : mapping, optional
        Config fields that may change while the node runs -> ``callback(new_config)``.
    vehicle : bool
        Whether the node models the vehicle (declares and loads ``vehicle_config``).
    **kwargs
        Passed to ``rclpy.lifecycle.LifecycleNode`` (``context``, ``parameter_overrides``, ...).

    A subclass builds itself in ``setup`` and starts its timers in ``start``
    (:class:`~seal_msgs_py.managed.ManagedNode`), not in its constructor, which only calls this one.
    """

    #: whether the node publishes on /diagnostics (``self.pub_diag``)
    DIAGNOSTICS = True

    def __init__(self, name: str, config_cls, default_config, *, live: Mapping[str, Callable[[Any], None]] | None = None,
                 vehicle: bool = True, **kwargs):
        super().__init__(name, **kwargs)
        logger = self.get_logger()
        self._once = OnceLog(logger.warning, logger.info)
        self.rejects = RejectLog(logger.warning)
        auto = ParameterDescriptor(description="configure and activate at start (false: wait for the lifecycle "
                                   "transitions, e.g. from the launcher)", read_only=True,
                                   additional_constraints=restart_hint("autostart"))
        self.autostart = bool(self.declare_parameter("autostart", True, auto).value)
        self.config_path = self._string_param("config", "node YAML in the ROS 2 parameter layout; empty = "
                                              f"the package's {default_config}") or str(default_config)
        self.cfg = declare_node_config(self, config_cls, self.config_path, live=live)
        self.vehicle = load_vehicle(self._vehicle_file() or None) if vehicle else None
        self.pub_diag = self.publisher(DiagnosticArray, topics.DIAGNOSTICS, topics.RELIABLE) if self.DIAGNOSTICS else None
        check_declared(self)  # a typo in a -p name fails here, before anything is built
        if self.autostart:
            self.bring_up()

    def _string_param(self, name: str, description: str) -> str:
        d = ParameterDescriptor(description=description, read_only=True, additional_constraints=restart_hint(name))
        return str(self.declare_parameter(name, "", d).value)

    def _vehicle_file(self) -> str:
        if hasattr(self.cfg, VEHICLE_PARAM):  # a field of the node's config: declared with it
            return getattr(self.cfg, VEHICLE_PARAM)
        return self._string_param(VEHICLE_PARAM, "vehicle YAML; empty = seal_msgs_py/config/vehicle.yaml")

    # ------------------------------------------------------------------ clock
    def now(self) -> float:
        """Node-clock time [s] (simulated time with ``use_sim_time``)."""
        return self.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------------------ logging
    def log(self, level: str, text: str) -> None:
        """Log at ``level`` ("error", "warning" or anything else = info)."""
        logger = self.get_logger()
        if level == "error":
            logger.error(text)
        elif level == "warning":
            logger.warning(text)
        else:
            logger.info(text)

    def warn_once(self, key: str, text: str) -> bool:
        """Warn ``text`` unless condition ``key`` was already reported and not cleared since; True if logged."""
        return self._once.say(key, text)

    def info_once(self, key: str, text: str) -> bool:
        """As :meth:`warn_once`, at info level."""
        return self._once.say(key, text, warn=False)

    def clear(self, key: str, text: str | None = None) -> bool:
        """Condition ``key`` is gone: it will be reported again; logs ``text`` (info) if it was active."""
        return self._once.clear(key, text)

    def reported(self, *keys: str) -> bool:
        """Whether any of the conditions ``keys`` is reported and not cleared."""
        return self._once.any(*keys)

    def reject(self, kind: str, err) -> None:
        """Log rejected input of ``kind`` (rate-limited, counted: :class:`~seal_msgs_py.node_log.RejectLog`)."""
        self.rejects.reject(kind, err)

    def flush_rejects(self) -> None:
        """Write the rejection counts whose period has passed (call from a timer)."""
        if self.rejects.pending:
            self.rejects.flush()

    # ------------------------------------------------------------------ diagnostics
    def publish_diagnostic(self, name: str, message: str, values: Mapping[str, object], level=DiagnosticStatus.OK,
                           hardware_id: str = "", stamp: float | None = None) -> None:
        """Publish one status on ``/diagnostics``: ``level`` (``DiagnosticStatus.OK`` ... or an int 0-3), every
        value as a string, stamped ``stamp`` [s] (default: :meth:`now`, at least 0)."""
        lvl = level if isinstance(level, bytes) else bytes([int(level)])
        status = DiagnosticStatus(level=lvl, name=name, hardware_id=hardware_id, message=message,
                                  values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()])
        t = max(self.now(), 0.0) if stamp is None else stamp
        self.pub_diag.publish(DiagnosticArray(header=convert.header(t, ""), status=[status]))
