"""Test harness: each test gets its own ROS_DOMAIN_ID; nodes run as real processes.

- ``ros_env``: a private DDS domain (localhost discovery, fast-discovery Fast DDS profile)
  for the test process and every node it starts.
- ``launch``: start a console script as a separate process in that domain; on failure the
  process's stderr is attached to the test report.
- ``ros_client``: an rclpy node with its own Context in the test process, with helpers that
  spin until a condition holds.
"""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

import gerotor_ros.ros  # noqa: F401  (prepares AMENT_PREFIX_PATH before rclpy is imported)
from gerotor_ros.ros.runtime import FAST_DISCOVERY_PROFILE

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config'
BIN = Path(sys.executable).parent
_counter = itertools.count()


def _domain_id() -> int:
    """Return a domain id unique to this test among parallel xdist workers (1..230)."""
    worker = os.environ.get('PYTEST_XDIST_WORKER', 'gw0')
    index = int(worker[2:]) if worker[2:].isdigit() else 0
    return 1 + (index % 2) * 115 + next(_counter) % 115


@pytest.fixture
def ros_env(monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    """Isolate the test in its own DDS domain; return the environment for child processes."""
    monkeypatch.setenv('ROS_DOMAIN_ID', str(_domain_id()))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('FASTDDS_DEFAULT_PROFILES_FILE', str(FAST_DISCOVERY_PROFILE))
    monkeypatch.setenv('PYTHONUNBUFFERED', '1')
    monkeypatch.setenv('RCUTILS_LOGGING_BUFFERED_STREAM', '0')
    return dict(os.environ)


class NodeProcess:
    """A node started as its console script, with stdout/stderr captured to files."""

    def __init__(
        self,
        name: str,
        argv: list[str],
        env: dict[str, str],
        log_dir: Path,
        cwd: Path | None = None,
    ) -> None:
        self.name = name
        self.argv = argv
        self.stdout_path = log_dir / f'{name}.stdout'
        self.stderr_path = log_dir / f'{name}.stderr'
        self._stdout = self.stdout_path.open('wb')
        self._stderr = self.stderr_path.open('wb')
        self.proc = subprocess.Popen(
            argv, env=env, stdout=self._stdout, stderr=self._stderr, cwd=cwd or log_dir
        )

    @property
    def stderr(self) -> str:
        return self.stderr_path.read_text(errors='replace')

    @property
    def stdout(self) -> str:
        return self.stdout_path.read_text(errors='replace')

    def alive(self) -> bool:
        return self.proc.poll() is None

    def assert_alive(self) -> None:
        assert self.alive(), (
            f'{self.name} exited with {self.proc.returncode}; stderr:\n{self.stderr}'
        )

    def wait(self, timeout: float = 20.0) -> int:
        return self.proc.wait(timeout=timeout)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        """Send ``sig`` and wait; kill after ``timeout`` s. Return the exit code."""
        if self.alive():
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._stdout.close()
        self._stderr.close()
        return self.proc.returncode


@pytest.fixture
def launch(
    ros_env: dict[str, str], request: pytest.FixtureRequest, tmp_path: Path
) -> Iterator[Callable[..., NodeProcess]]:
    """Return ``start(executable, *ros_args, params_file=None, args=())`` -> NodeProcess."""
    started: list[NodeProcess] = []
    request.node.stash[_PROCS] = started

    def start(
        executable: str,
        *ros_args: str,
        params_file: str | Path | None = None,
        args: tuple[str, ...] = (),
        env: dict[str, str] | None = None,
    ) -> NodeProcess:
        argv = [str(BIN / executable), *args, '--ros-args']
        if params_file is not None:
            argv += ['--params-file', str(params_file)]
        argv += list(ros_args)
        proc = NodeProcess(
            f'{executable}-{len(started)}', argv, {**ros_env, **(env or {})}, tmp_path
        )
        started.append(proc)
        return proc

    yield start
    for proc in started:
        proc.stop()


_PROCS = pytest.StashKey[list]()


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[Any]) -> Any:
    """Attach the stderr of every node process of a failed test to its report."""
    report = yield
    if report.failed:
        for proc in item.stash.get(_PROCS, []):
            report.sections.append((f'stderr of {proc.name}', proc.stderr[-20000:]))
    return report


class RosClient:
    """An rclpy node in the test process, on its own Context, with spin-until helpers."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('test_client', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    def spin_until(self, condition: Callable[[], bool], timeout: float = 15.0) -> bool:
        """Spin until ``condition()`` is true; return False on timeout."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return condition()

    def node_names(self) -> set[str]:
        return {
            (ns.rstrip('/') + '/' + name) for name, ns in self.node.get_node_names_and_namespaces()
        }

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


@pytest.fixture
def ros_client(ros_env: dict[str, str]) -> Iterator[RosClient]:
    client = RosClient()
    yield client
    client.close()
