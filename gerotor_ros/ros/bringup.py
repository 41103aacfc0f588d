"""``gerotor up``: start the rig graph as separate processes and show a live status.

The same graph as ``launch/rig.launch.py`` for installs without ``ros2 launch``: sim_rig (with
a scenario), band_rms, tsa and detector, each with its ``config/<node>.yaml`` and the scenario
file. Ctrl-C (or the end of a finite simulation) stops every process cleanly.
"""

from __future__ import annotations

import math
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from gerotor_ros.core.errors import GerotorError
from gerotor_ros.core.monitoring.alarms import level_name
from gerotor_ros.executables import MONITOR_NODES
from gerotor_ros.paths import config_dir, scenario_file


@dataclass
class Alert:
    """One level change seen on ``alerts`` (data time of the change when known)."""

    name: str
    level: str
    message: str
    wall_s: float


@dataclass
class RigStatus:
    """What the status screen shows, updated from the topics."""

    speed_rpm: float = math.nan
    simulated_s: float = math.nan
    levels: dict[str, float] = field(default_factory=dict)
    dba: float = math.nan
    states: dict[str, str] = field(default_factory=dict)
    alerts: list[Alert] = field(default_factory=list)
    crashes: dict[str, list[int]] = field(default_factory=dict)
    """Exit codes of each node's unexpected exits (restarted or not)."""
    exit_code: int = 0
    """0: ran and stopped cleanly; 3: nodes crashed and were restarted; 1: a node failed."""

    def line(self) -> str:
        """Return the one-line status."""
        lv = self.levels
        states = '  '.join(f'{k.split("/", 1)[1]} {v}' for k, v in sorted(self.states.items())
                           if k in ('gerotor/cavitation', 'gerotor/backlash_impact'))  # fmt: skip
        return (
            f't {self.simulated_s:6.1f} s | {self.speed_rpm:6.0f} rpm | '
            f'accel_x rms {lv.get("rms_overall_m_s2", math.nan):7.1f} '
            f'rms1 {lv.get("rms1_m_s2", math.nan):7.1f} '
            f'rms2 {lv.get("rms2_m_s2", math.nan):7.1f} m/s^2 | '
            f'{self.dba:5.1f} dBA | {states}'
        )


MONITORS = MONITOR_NODES
"""The nodes the composed ``monitors`` executable hosts."""

RESTART_DELAYS_S = (0.5, 1.0, 2.0, 4.0, 8.0)
"""Back-off before each restart of a crashed node; after the last one it stays down."""

EXIT_RECOVERED = 3
"""Exit code of ``gerotor up`` when nodes crashed and were restarted."""


def node_executable(node: str) -> Path:
    """Return the console script of ``node``.

    Beside the running ``gerotor`` (a venv's bin, a colcon install's ``lib/gerotor_ros``),
    beside the interpreter, or on PATH.

    Raises
    ------
    GerotorError
        If none has it.
    """
    places = [Path(sys.argv[0]).resolve().parent, Path(sys.executable).parent]
    for place in places:
        if (place / node).is_file():
            return place / node
    found = shutil.which(node)
    if found:
        return Path(found)
    raise GerotorError(
        f'cannot find the {node} executable in {", ".join(map(str, places))} or on PATH'
    )


def _node_command(node: str, scenario: Path | None, extra: list[str]) -> list[str]:
    exe = node_executable(node)
    hosted = MONITORS if node == 'monitors' else (node,)
    argv = [str(exe), '--ros-args']
    for name in hosted:
        argv += ['--params-file', str(config_dir() / f'{name}.yaml')]
    if scenario is not None:
        argv += ['--params-file', str(scenario)]
    return argv + extra


def graph_nodes(record: bool, foxglove: bool = False) -> list[str]:
    """Return the ROS node names the monitors (recorder, live view) bring up."""
    return [*MONITORS, *(['recorder'] if record else []), *(['foxglove'] if foxglove else [])]


def start_graph(
    scenario: str | None,
    log_dir: Path,
    sim_args: list[str],
    record: Path | None = None,
    composed: bool = False,
    foxglove: bool = False,
) -> dict[str, subprocess.Popen[bytes]]:
    """Start the monitors (and the recorder) with their log files in ``log_dir``.

    With ``composed`` the three monitors run in one ``monitors`` process. The source
    (sim_rig) is started by :func:`start_source` once these are up, so that no subscriber
    misses the first frames.
    """
    log_dir.mkdir(parents=True, exist_ok=True)
    procs = {}
    monitors = ('monitors',) if composed else MONITORS
    extra = (('recorder',) if record is not None else ()) + (('foxglove',) if foxglove else ())
    for node in monitors + extra:
        procs[node] = spawn(node, scenario, log_dir, record)
    return procs


def spawn(
    node: str,
    scenario: str | None,
    log_dir: Path,
    record: Path | None = None,
    restart: bool = False,
) -> subprocess.Popen[bytes]:
    """Start one graph node, its output appended to ``log_dir/<node>.log``.

    A restarted recorder adds parts to the bag it was writing (``append``) rather than
    refusing the existing bag.
    """
    path = scenario_file(scenario) if scenario else None
    extra = ['-p', f'output:={record}'] if node == 'recorder' else []
    if node == 'recorder' and restart:
        extra += ['-p', 'append:=true']
    log = (log_dir / f'{node}.log').open('ab' if restart else 'wb')
    return subprocess.Popen(_node_command(node, path, extra), stdout=log, stderr=subprocess.STDOUT)


def start_source(
    scenario: str | None, log_dir: Path, sim_args: list[str]
) -> subprocess.Popen[bytes]:
    """Start sim_rig with the scenario."""
    path = scenario_file(scenario) if scenario else None
    log = (log_dir / 'sim_rig.log').open('wb')
    return subprocess.Popen(
        _node_command('sim_rig', path, sim_args), stdout=log, stderr=subprocess.STDOUT
    )


def _teardown_hung(log: Path) -> bool:
    """Return whether a node's log ends with its teardown watchdog's dump (not a failure)."""
    from gerotor_ros.ros.node import TEARDOWN_HUNG

    try:
        tail = log.read_bytes()[-20000:].decode(errors='replace')
    except OSError:
        return False
    dump = tail.rfind(TEARDOWN_HUNG)
    return dump >= 0 and ('destroy_node' in tail[dump:] or 'shutdown' in tail[dump:])


def stop_graph(procs: dict[str, subprocess.Popen[bytes]], timeout: float = 10.0) -> dict[str, int]:
    """SIGINT every process, wait, kill what does not stop; return the exit codes."""
    for proc in procs.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout
    codes = {}
    for name, proc in procs.items():
        try:
            codes[name] = proc.wait(timeout=max(deadline - time.monotonic(), 0.1))
        except subprocess.TimeoutExpired:
            proc.kill()
            codes[name] = proc.wait()
    return codes


def run_up(
    scenario: str | None,
    out: Path,
    duration_s: float | None,
    rate_factor: float,
    stream: TextIO = sys.stdout,
    record: Path | None = None,
    composed: bool = False,
    restart: bool = True,
    foxglove: bool = False,
) -> RigStatus:
    """Run the graph until Ctrl-C or the end of ``duration_s`` simulated seconds.

    ``composed`` runs the three monitors in one process (``monitors``); ``foxglove`` adds
    the live view (its WebSocket server on ws://127.0.0.1:8765). A monitor or the
    recorder that exits unexpectedly is reported and, with ``restart``, started again after
    RESTART_DELAYS_S (the others keep running; a restarted recorder adds a part to the same
    bag); without ``restart`` the whole graph stops. ``status.exit_code`` says what happened.
    """
    # ROS loads only once the graph runs: the helpers above (node_executable, ...) need none.
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from gerotor_ros.ros import qos
    from gerotor_ros.ros.messages import DiagnosticArray, JointState, feature_values

    # SIGTERM (a service manager, `timeout`) must stop the children too, as Ctrl-C does; a
    # shell starts background jobs with SIGINT ignored, and Python keeps an inherited
    # "ignore": Ctrl-C (or a supervisor's SIGINT) must stop the graph all the same. The flag
    # tells the stop from a failure when the interrupt lands inside rclpy's C++ code, which
    # turns it into pybind11's "Unable to convert call argument" RuntimeError.
    stop_requested = False

    def on_stop(signum: int, frame: Any) -> None:
        nonlocal stop_requested
        stop_requested = True
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, on_stop)
    previous_int = signal.signal(signal.SIGINT, on_stop)
    sim_args = ['-p', f'rate_factor:={rate_factor}']
    if duration_s:
        sim_args += ['-p', f'duration_s:={duration_s}']
    status = RigStatus()
    tty = stream.isatty()
    procs = start_graph(scenario, out / 'logs', sim_args, record, composed, foxglove)
    context = None
    node = None
    executor = None
    try:
        context = rclpy.Context()
        try:
            # Ctrl-C is ours to handle (stop the children), not rclpy's.
            from rclpy.signals import SignalHandlerOptions

            rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
        except (ImportError, TypeError):
            rclpy.init(context=context)
        node = rclpy.create_node('gerotor_up', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        start = time.monotonic()
        # Wait until every monitor (and the recorder) is on the graph, then start the source.
        subscribers = graph_nodes(record is not None, foxglove)
        wanted = {f'/gerotor/{n}' for n in subscribers}
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and context.ok():
            executor.spin_once(timeout_sec=0.1)
            names = {ns.rstrip('/') + '/' + n for n, ns in node.get_node_names_and_namespaces()}
            if wanted <= names:
                break
        executor.spin_once(timeout_sec=0.5)
        # Every monitor and the recorder subscribe to daq/frames: the source waits for them all.
        sim_args = [*sim_args, '-p', f'wait_for_subscribers:={len(subscribers)}']
        procs = {'sim_rig': start_source(scenario, out / 'logs', sim_args), **procs}

        def on_diag(msg: Any) -> None:
            for s in msg.status:
                status.states[s.name] = level_name(s.level)
                if s.name == 'gerotor/sim_rig':
                    kv = {k.key: k.value for k in s.values}
                    status.simulated_s = float(kv.get('simulated_s', 'nan'))

        def on_alerts(msg: Any) -> None:
            for s in msg.status:
                level = level_name(s.level)
                status.alerts.append(Alert(s.name, level, s.message, time.monotonic() - start))
                # The detector's own status on alerts is news about the stream (its end).
                kind = 'NOTE' if s.name == 'gerotor/detector' else 'ALERT'
                print(f'\n{kind} {s.name}: {level} - {s.message}', file=stream, flush=True)

        def on_monitor(msg: Any) -> None:
            status.speed_rpm = feature_values(msg).get('speed_rpm', math.nan)

        def on_levels(msg: Any) -> None:
            status.levels = feature_values(msg)

        def on_mic(msg: Any) -> None:
            status.dba = feature_values(msg).get('dba', math.nan)

        node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, qos.EVENTS)
        node.create_subscription(DiagnosticArray, '/gerotor/alerts', on_alerts, qos.EVENTS)
        node.create_subscription(JointState, '/gerotor/monitor/accel_x', on_monitor, qos.STREAM)
        node.create_subscription(JointState, '/gerotor/band_rms/accel_x', on_levels, qos.STREAM)
        node.create_subscription(JointState, '/gerotor/band_rms/mic', on_mic, qos.STREAM)
        last_print = 0.0
        pending: dict[str, float] = {}  # node -> monotonic time of its restart
        given_up: set[str] = set()

        def supervise(
            procs: dict[str, subprocess.Popen[bytes]],
            pending: dict[str, float],
            given_up: set[str],
            now: float,
        ) -> bool:
            """Restart crashed nodes when due; return True when the graph must stop."""
            for name, proc in procs.items():
                if name == 'sim_rig' or name in pending or name in given_up:
                    continue
                if proc.poll() is None:
                    continue
                codes = status.crashes.setdefault(name, [])
                codes.append(int(proc.returncode))
                logs = out / 'logs' / f'{name}.log'
                if not restart:
                    print(f'\n{name} exited with code {proc.returncode}; stopping (see {logs})',
                          file=stream, flush=True)  # fmt: skip
                    return True
                if len(codes) > len(RESTART_DELAYS_S):
                    given_up.add(name)
                    print(f'\n{name} exited with code {proc.returncode} {len(codes)} times; '
                          f'left stopped, the others go on (see {logs})',
                          file=stream, flush=True)  # fmt: skip
                    continue
                delay = RESTART_DELAYS_S[len(codes) - 1]
                pending[name] = now + delay
                print(f'\n{name} exited with code {proc.returncode}; restarting in {delay:g} s '
                      f'(restart {len(codes)} of {len(RESTART_DELAYS_S)}; see {logs})',
                      file=stream, flush=True)  # fmt: skip
            for name, due in list(pending.items()):
                if now >= due:
                    procs[name] = spawn(name, scenario, out / 'logs', record, restart=True)
                    del pending[name]
            return False

        while True:
            executor.spin_once(timeout_sec=0.1)
            if not context.ok():
                # rclpy's own SIGINT handler shut the context down: that is a Ctrl-C too.
                raise KeyboardInterrupt
            now = time.monotonic()
            if now - last_print >= (0.5 if tty else 2.0):
                last_print = now
                print(
                    ('\r' if tty else '') + status.line(),
                    end='' if tty else '\n',
                    file=stream,
                    flush=True,
                )
            if procs['sim_rig'].poll() is not None:
                # The source finished: give the monitors a moment to publish their last frames.
                end = time.monotonic() + 2.0
                while time.monotonic() < end:
                    executor.spin_once(timeout_sec=0.1)
                break
            if supervise(procs, pending, given_up, now):
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        print('\nstopping...', file=stream)
    except RuntimeError:
        if not stop_requested:
            raise
        print('\nstopping...', file=stream)
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)
        codes = stop_graph(procs)
        # An interrupt inside a callback can leave the executor waiting for that callback:
        # bounded shutdown, so Ctrl-C never hangs here.
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        if context is not None:
            context.try_shutdown()
    bad = {n: c for n, c in codes.items() if c not in (0, -2, 130)}
    hung = {n for n in bad if _teardown_hung(out / 'logs' / f'{n}.log')}
    print(('\n' if tty else '') + f'stopped: exit codes {codes}', file=stream)
    if hung:
        # Everything of the node was released (bag closed) before its watchdog fired.
        print(
            f'middleware teardown hung in {sorted(hung)} after the node released all it had '
            "(upstream Fast DDS deadlock); ended by the node's watchdog",
            file=stream,
        )
        bad = {n: c for n, c in bad.items() if n not in hung}
    if bad:
        print(f'nodes failed: {bad}; logs in {out / "logs"}', file=stream)
    if status.crashes:
        print(f'crashes: {status.crashes}', file=stream)
    status.exit_code = (
        1 if bad or (status.crashes and not restart) else (EXIT_RECOVERED if status.crashes else 0)
    )
    return status
