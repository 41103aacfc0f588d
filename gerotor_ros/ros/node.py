"""Common node scaffolding: parameters from a spec, a heartbeat on /diagnostics, main()."""

from __future__ import annotations

import faulthandler
import signal
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

from gerotor_ros import interrupted_while_loading
from gerotor_ros.core.errors import GerotorError, ParameterError
from gerotor_ros.core.params import ParamSet
from gerotor_ros.ros import qos
from gerotor_ros.ros.errors import NodeFinishedError
from gerotor_ros.ros.messages import (
    DiagnosticArray,
    DiagnosticStatus,
    diagnostic_array,
    diagnostic_status,
)
from gerotor_ros.ros.params import HOSTED_NAMES, check_params_files, declare_params
from gerotor_ros.specs import check_together

try:
    from rclpy.event_handler import PublisherEventCallbacks
except ImportError:  # Humble: the same class lived in rclpy.qos_event
    from rclpy.qos_event import PublisherEventCallbacks


class GerotorNode(Node):
    """Base of every gerotor node.

    Declares the node's :class:`ParamSet` (``self.params`` holds the validated values),
    and publishes a ``gerotor/<node>`` status on ``/diagnostics`` about once a second from
    :meth:`node_status`. Subclasses count dropped input in ``self.errors`` and report the
    last problem with :meth:`report_error`.
    """

    SPECS: ParamSet = ParamSet([])

    def __init__(self, name: str, **kwargs: Any) -> None:
        super().__init__(name, namespace=kwargs.pop('namespace', None) or '/gerotor', **kwargs)
        self.params: dict[str, Any] = declare_params(
            self, self.SPECS, self.on_params_changed, lambda v: check_together(name, v)
        )
        self.errors = 0
        self.publish_waits = 0  # publishes retried because a subscriber lagged
        self.error_kinds: dict[str, int] = {}
        self.last_error = ''
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', qos.EVENTS)
        self._heartbeat = self.create_timer(1.0, self._publish_heartbeat)

    def create_publisher(self, *args: Any, **kwargs: Any) -> Any:  # noqa: D102 (rclpy's)
        # rclpy gives every publisher two QoS-event handlers by default, and the executor
        # rebuilds its wait set from every handler on each wake-up: with the ~70 feature
        # publishers of a tsa node that was a third of its CPU. An incompatible QoS is still
        # reported, by the subscribing side's own handler (ours keep theirs).
        kwargs.setdefault('event_callbacks', PublisherEventCallbacks(use_default_callbacks=False))
        return super().create_publisher(*args, **kwargs)

    def on_params_changed(self, changed: dict[str, Any]) -> None:
        """Apply changed run-time parameters; the default stores them."""
        self.params.update(changed)

    def publish_paced(self, publisher: Any, msg: Any, what: str, patience_s: float) -> bool:
        """Publish ``msg``; while a reliable subscriber's queue is full, wait for it.

        Fast DDS refuses a sample ("cannot publish data") when a reliable subscriber has
        not acknowledged the publisher's whole history: a recorder or a monitor that cannot
        keep up. A source that can wait (the simulator, the player) passes a long
        ``patience_s`` and so slows to what its subscribers take, losing nothing; a DAQ
        passes a short one. Past it the message is dropped, counted and reported. Returns
        whether it was published.
        """
        deadline = time.monotonic() + patience_s
        while True:
            try:
                publisher.publish(msg)
                return True
            except _rclpy.RCLError as exc:
                if not self.context.ok():
                    raise  # shutting down: the caller's stop, not a slow subscriber
                if time.monotonic() >= deadline:
                    self.report_error(
                        f'{what} not published: the subscribers do not keep up ({exc})',
                        'publish failed',
                    )
                    return False
                self.publish_waits += 1
                time.sleep(PUBLISH_RETRY_S)

    def destroy_node(self) -> None:
        """Destroy the node's ROS entities; a subclass releases its own resources first.

        In a node's own process (:func:`run_nodes`) this arms the teardown watchdog: all that
        is left is the middleware's part.
        """
        if _IN_NODE_PROCESS:
            arm_teardown_watchdog()
        super().destroy_node()

    def report_error(self, what: str, kind: str = 'bad input') -> None:
        """Count and log (throttled) one dropped input of ``kind``; the node keeps running."""
        self.errors += 1
        self.error_kinds[kind] = self.error_kinds.get(kind, 0) + 1
        self.last_error = what
        self.get_logger().warning(what, throttle_duration_sec=5.0)

    def node_status(self) -> tuple[str, str, dict[str, Any]]:
        """Return ``(level, message, values)`` of this node for /diagnostics."""
        if self.errors:
            counts = ', '.join(f'{n} {k}' for k, n in sorted(self.error_kinds.items()))
            values: dict[str, Any] = {'dropped_inputs': self.errors}
            values.update(
                {k.replace(' ', '_').replace('/', '_'): n for k, n in self.error_kinds.items()}
            )
            return 'WARN', f'{counts}; last: {self.last_error}', values
        return 'OK', 'running', {}

    def extra_statuses(self) -> list[DiagnosticStatus]:
        """Return further statuses to publish with the heartbeat (sensors, alarms)."""
        return []

    def publish_statuses(self, statuses: Sequence[DiagnosticStatus]) -> None:
        """Publish ``statuses`` on /diagnostics stamped with the node clock."""
        self._diagnostics_pub.publish(
            diagnostic_array(statuses, self.get_clock().now().nanoseconds)
        )

    def status(
        self, name: str, level: str, message: str, values: dict[str, Any]
    ) -> DiagnosticStatus:
        """Build one DiagnosticStatus with this node's hardware id."""
        return diagnostic_status(name, level, message, self.get_fully_qualified_name(), values)

    def _publish_heartbeat(self) -> None:
        level, message, values = self.node_status()
        statuses = [self.status(f'gerotor/{self.get_name()}', level, message, values)]
        self.publish_statuses(statuses + self.extra_statuses())


TEARDOWN_WATCHDOG_S = 5.0
"""Longest the middleware may take to destroy a node's entities and shut down once the node
released everything of its own (bag closed, device stopped). Fast DDS 3.2 can deadlock in
that teardown when a remote endpoint vanishes during a discovery timer pass (upstream
eProsima/Fast-DDS#6502): then a C-level watchdog (``faulthandler``, which needs no GIL)
dumps the stacks and ends the process, instead of a hang that a supervisor must kill."""

TEARDOWN_HUNG = 'Timeout ('
"""How a watchdog's dump begins (faulthandler's words); ``gerotor up`` looks for it."""


def arm_teardown_watchdog() -> None:
    """Start the teardown watchdog (idempotent: the first call's deadline holds)."""
    global _WATCHDOG_ARMED
    if not _WATCHDOG_ARMED:
        _WATCHDOG_ARMED = True
        faulthandler.dump_traceback_later(TEARDOWN_WATCHDOG_S, exit=True, file=sys.stderr)


_WATCHDOG_ARMED = False
_IN_NODE_PROCESS = False  # set by run_nodes: tests that build nodes in-process arm nothing

SHUTDOWN_WAIT_S = 0.5
"""How long an error that may be a Ctrl-C waits for rclpy to shut the context down (s)."""

PUBLISH_RETRY_S = 0.005
"""Wait between attempts to publish to subscribers whose queues are full (s)."""

LINGER_S = 0.3
"""How long a finished node stays on the graph: its last messages still go out (the middleware
sends in the background; a process that exits at once can take the last block with it).
Shorter than a detector's ``stale_after_s``, so the end is not read as a fault."""


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Initialise ROS, build the node, spin until Ctrl-C or SIGTERM; return an exit code.

    A bad parameter or any core error during construction is printed as one line on stderr
    (exit code 2) instead of a traceback.
    """
    return run_nodes([factory], args)


def _quiet_half_built_tasks(unraisable: Any) -> None:
    """Drop rclpy's error about a Task that Ctrl-C interrupted while it was being built.

    A KeyboardInterrupt inside ``rclpy.task.Task.__init__`` leaves an object without
    ``_exception``; its ``Future.__del__`` then raises AttributeError, which Python prints as
    a traceback at exit although nothing was lost. Everything else goes to the default hook.
    """
    exc = unraisable.exc_value
    if (
        isinstance(exc, AttributeError)
        and "'_exception'" in str(exc)
        and getattr(unraisable.object, '__qualname__', '') == 'Future.__del__'
    ):
        return
    sys.__unraisablehook__(unraisable)


def run_nodes(factories: Sequence[Callable[[], Node]], args: Sequence[str] | None = None) -> int:
    """Run several nodes in one process and one executor (see :func:`run_node`).

    One executor wake-up serves every node whose input is ready, so nodes that subscribe to
    the same stream cost less together than as separate processes (rclpy's per-message
    overhead is paid per process). Each node still reads its own parameters
    (``/**/<node>:`` keys of the params files).
    """
    global _IN_NODE_PROCESS
    _IN_NODE_PROCESS = True
    argv = list(args) if args is not None else sys.argv
    sys.unraisablehook = _quiet_half_built_tasks
    if signal.getsignal(signal.SIGINT) is interrupted_while_loading:
        # Ctrl-C is a KeyboardInterrupt again from here; rclpy.init installs its handler.
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        # rcl parses the params files in init and fails with a traceback; read them first.
        check_params_files(argv)
        rclpy.init(args=argv)
    except KeyboardInterrupt:
        return 130
    except ParameterError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    except _rclpy.RCLError as exc:
        print(f'error: ROS arguments: {str(exc).splitlines()[-1]}', file=sys.stderr)
        return 2
    # A plain -p in a composed process reaches every hosted node: a name that one of them
    # knows is not a typo for the others.
    HOSTED_NAMES.clear()
    HOSTED_NAMES.update(n for f in factories for n in getattr(f, 'SPECS', ParamSet([])).names())
    nodes: list[Node] = []
    where = ''
    try:
        try:
            for factory in factories:
                where = (
                    f' in {getattr(factory, "__name__", factory)}' if len(factories) > 1 else ''
                )
                nodes.append(factory())
        except (ParameterError, GerotorError) as exc:
            print(f'error{where}: {exc}', file=sys.stderr)
            return 2
        # rclpy's EventsExecutor spun at 100 % CPU in spin() and lost events in spin_once()
        # here (Kilted wheels); the single-threaded executor is used.
        executor = SingleThreadedExecutor()
        for node in nodes:
            executor.add_node(node)
        executor.spin()
    except NodeFinishedError as done:
        if nodes:
            nodes[0].get_logger().info(str(done))
        time.sleep(LINGER_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (_rclpy.RCLError, RuntimeError) as exc:
        # Ctrl-C shuts the context down while a callback may be publishing: its "context is
        # invalid" error is the stop itself, not a failure. A SIGINT that lands inside
        # rclpy's C++ call taking a message surfaces as pybind11's "Unable to convert call
        # argument" RuntimeError (gerotor up's Ctrl-C test caught it once): the context goes
        # down a moment later, which is what tells the stop from a real failure.
        if 'Unable to convert call argument' in str(exc):
            deadline = time.monotonic() + SHUTDOWN_WAIT_S
            while rclpy.ok() and time.monotonic() < deadline:
                time.sleep(0.01)
        if rclpy.ok():
            raise
    finally:
        for node in nodes:
            node.destroy_node()  # a node releases its own resources, then arms the watchdog
        arm_teardown_watchdog()
        if rclpy.ok():
            rclpy.shutdown()
        # The middleware is down: what remains (interpreter exit) is not watched.
        faulthandler.cancel_dump_traceback_later()
    return 0
