"""``ManagedNode``: an ``rclpy.lifecycle`` node built in parts, the lifecycle of every SEAL-py node.

A subclass does not build itself in its constructor but in four hooks the transitions call:

* ``configure``: the packages named in ``WARM`` have their numba kernels compiled or loaded
  (:func:`seal_msgs_py.warmup.warm_up_packages`), then :meth:`setup` makes the core, the publishers
  (:meth:`publisher`: lifecycle publishers, silent while the node is inactive), the subscriptions and
  the services; a ``ValueError`` there (bad input) fails the transition and the node stays
  ``unconfigured``;
* ``activate``: the publishers are enabled and :meth:`start` starts the timers (:meth:`timer`),
  threads and the messages sent once;
* ``deactivate``: :meth:`stop`, and the timers of :meth:`start` are destroyed;
* ``cleanup``: :meth:`teardown` (what :meth:`setup` holds besides ROS entities), and every entity
  :meth:`setup` made is destroyed; ``shutdown`` stops and tears down.

:meth:`bring_up` runs ``configure`` and ``activate`` at once and re-raises what made one fail (the
``autostart`` of :class:`seal_msgs_py.seal_node.SealNode`). The lifecycle services are rclpy's:
``/<node>/change_state``, ``/<node>/get_state`` (``ros2 lifecycle set /<node> configure``).
"""
from __future__ import annotations

from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn

from . import convert
from .warmup import warm_up_packages

SUCCESS, FAILURE, ERROR = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE, TransitionCallbackReturn.ERROR


class ManagedNode(LifecycleNode):
    """A lifecycle node with the parts ``setup`` / ``start`` / ``stop`` / ``teardown`` (module docstring)."""

    #: packages whose compiled kernels the node calls (seal_msgs_py's are always warmed)
    WARM: tuple[str, ...] = ()

    def __init__(self, name: str, **kwargs):
        super().__init__(name, **kwargs)
        self._made: dict[str, list] = {}  # entities made by setup() (cleanup destroys them)
        self._started: list = []  # timers made by start() (deactivate destroys them)
        self._failure: BaseException | None = None  # what made the last transition fail
        self._bringing_up = False
        self.active = False  # lifecycle state 'active'

    def bring_up(self) -> None:
        """Configure and activate now; re-raises what made a transition fail."""
        self._bringing_up = True
        try:
            for step, trigger in (("configure", self.trigger_configure), ("activate", self.trigger_activate)):
                if trigger() != SUCCESS:
                    err, self._failure = self._failure, None
                    if err is not None:
                        raise err
                    raise RuntimeError(f"{self.get_name()}: {step} failed")
        finally:
            self._bringing_up = False

    # ------------------------------------------------------------------ the node's parts (subclasses)
    def setup(self) -> None:
        """Build the core, publishers, subscriptions and services (``configure``)."""

    def start(self) -> None:
        """Start timers and threads, publish what is sent once (``activate``); timers through :meth:`timer`."""

    def stop(self) -> None:
        """Stop what :meth:`start` started besides its timers (``deactivate``)."""

    def teardown(self) -> None:
        """Release what :meth:`setup` holds besides ROS entities (``cleanup``, ``shutdown``)."""

    def publisher(self, msg_type, topic: str, qos):
        """A lifecycle publisher (silent while the node is inactive); ``qos`` a ``seal_msgs_py.topics`` spec."""
        return self.create_lifecycle_publisher(msg_type, topic, convert.qos_profile(qos))

    def subscribe(self, msg_type, topic: str, callback, qos):
        """A subscription; ``qos`` a ``seal_msgs_py.topics`` spec."""
        return self.create_subscription(msg_type, topic, callback, convert.qos_profile(qos))

    def timer(self, period_s: float, callback, clock=None):
        """A timer made in :meth:`start`: destroyed again by ``deactivate``."""
        t = self.create_timer(period_s, callback, clock=clock)
        self._started.append(t)
        return t

    # ------------------------------------------------------------------ transitions
    def _entities(self) -> dict[str, list]:
        return {"publisher": list(self.publishers), "subscription": list(self.subscriptions),
                "service": list(self.services), "client": list(self.clients), "timer": list(self.timers)}

    def _failed(self, step: str, e: BaseException):
        self._failure = e
        if not self._bringing_up:  # bring_up re-raises it (run_node prints a ValueError as one line)
            self.get_logger().error(f"{step} failed: {' '.join(str(e).split())}")
        return FAILURE if isinstance(e, ValueError) else ERROR

    def on_configure(self, state):
        before = {k: set(map(id, v)) for k, v in self._entities().items()}
        try:
            warm_up_packages(self.WARM, log=self.get_logger().info)
            self.setup()
        except Exception as e:  # noqa: BLE001 - reported, the node stays unconfigured (and holds nothing)
            self._made = self._made_since(before)
            self._destroy_made()
            return self._failed("configure", e)
        self._made = self._made_since(before)
        return SUCCESS

    def _made_since(self, before: dict[str, set]) -> dict[str, list]:
        return {k: [x for x in v if id(x) not in before[k]] for k, v in self._entities().items()}

    def _destroy_made(self) -> None:
        for kind, items in self._made.items():
            destroy = self.destroy_lifecycle_publisher if kind == "publisher" else getattr(self, f"destroy_{kind}")
            for x in items:
                destroy(x)
        self._made = {}

    def on_activate(self, state):
        try:
            ret = super().on_activate(state)  # the lifecycle publishers
            self.start()
        except Exception as e:  # noqa: BLE001
            return self._failed("activate", e)
        self.active = True
        return ret

    def on_deactivate(self, state):
        self._stop_started()
        return super().on_deactivate(state)

    def _stop_started(self) -> None:
        self.active = False
        self.stop()
        for t in self._started:
            self.destroy_timer(t)
        self._started = []

    def on_cleanup(self, state):
        self.teardown()
        self._destroy_made()
        return SUCCESS

    def on_shutdown(self, state):
        if self.active:
            self._stop_started()
        self.teardown()
        return SUCCESS

    def on_error(self, state):
        self.get_logger().error(f"lifecycle error in state '{state.label}'")
        return SUCCESS
