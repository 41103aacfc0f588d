"""One thin module per executable; each exposes ``main(args=None)``.

Imported first by every node executable, before rclpy and numba load (seconds on a busy
machine). A Ctrl-C in that time would raise KeyboardInterrupt inside whichever C extension
is loading (rclpy's then reads "ImportError: initialization failed", exit code 1): a node
that has not started has nothing to close, so it exits at once with 128 + SIGINT, the
shell's code for an interrupted program. :func:`gerotor_ros.ros.node.run_nodes` puts
Python's handler back before rclpy installs its own.
"""

import os
import signal
import sys

from gerotor_ros import interrupted_while_loading

# At once, before anything else loads (even the list of executables takes milliseconds).
_FRESH = signal.getsignal(signal.SIGINT) is signal.default_int_handler
try:
    if _FRESH:
        signal.signal(signal.SIGINT, interrupted_while_loading)
except ValueError:  # imported outside the main thread: not a node's own process
    _FRESH = False

from gerotor_ros.executables import NAMES as EXECUTABLES  # noqa: E402

# Only a node's own process keeps it (not a test or a tool that imports a node module).
if _FRESH and os.path.splitext(os.path.basename(sys.argv[0]))[0] not in EXECUTABLES:
    signal.signal(signal.SIGINT, signal.default_int_handler)
