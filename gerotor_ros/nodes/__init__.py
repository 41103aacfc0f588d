"""One thin module per executable; each exposes ``main(args=None)``.

Imported first by every node executable, before rclpy and numba load (seconds on a busy
machine). A Ctrl-C in that time would raise KeyboardInterrupt inside whichever C extension
is loading (rclpy's then reads "ImportError: initialization failed", exit code 1): a node
that has not started has nothing to close, so it exits at once with 128 + SIGINT, the
shell's code for an interrupted program. :func:`gerotor_ros.ros.node.run_nodes` puts
Python's handler back before rclpy installs its own.
"""

import signal
import sys
from pathlib import Path

# ROS-free: loads no rclpy (the handler must be in place before that starts loading).
from gerotor_ros.executables import NAMES as EXECUTABLES
from gerotor_ros.ros.runtime import interrupted_while_loading

# Only in a node's own process (not when a test or a tool imports a node module).
if Path(sys.argv[0]).stem in EXECUTABLES and signal.getsignal(signal.SIGINT) is (
    signal.default_int_handler
):
    signal.signal(signal.SIGINT, interrupted_while_loading)
