"""Processes that end with the process that started them (Linux: `prctl(PR_SET_PDEATHSIG)`).

A SIGKILLed host cannot clean up after itself, so its children must notice: an emulator started by
`rip-hil` (`hil/qemu.py`), and the worker processes of a Hydra multirun (`-m`), which joblib's loky
backend keeps alive after their launcher dies, each still training in its own run directory.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

_PR_SET_PDEATHSIG = 1
LINUX = sys.platform.startswith("linux")
# The pid of the process that ran a rip-* tool's Hydra app: its multirun workers see another pid.
LAUNCHER_PID_VARIABLE = "RIP_TORCHRL_LAUNCHER_PID"


def die_with_parent(signum: int = signal.SIGKILL) -> None:
    """Have the kernel send `signum` to this process when its parent dies (Linux only; elsewhere nothing).
    Also usable as a `subprocess.Popen(preexec_fn=...)`, in the child before it execs."""
    if not LINUX:
        return
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(_PR_SET_PDEATHSIG, int(signum), 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")


def mark_launcher() -> None:
    """Called by the process that runs a Hydra app; its multirun workers inherit the mark."""
    os.environ[LAUNCHER_PID_VARIABLE] = str(os.getpid())


def end_with_launcher() -> None:
    """In a multirun job's worker (a child of the marked launcher): SIGTERM when the launcher dies. In the
    launcher itself, or in a process the launcher's worker started in turn, nothing changes."""
    launcher = os.environ.get(LAUNCHER_PID_VARIABLE)
    if launcher is not None and int(launcher) != os.getpid() and os.getppid() == int(launcher):
        die_with_parent(signal.SIGTERM)
