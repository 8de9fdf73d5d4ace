"""A `rip-train -m` sweep killed with SIGKILL leaves no job running: joblib's worker processes outlive their
launcher unless told otherwise, and would go on training (and holding their run directories' locks)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

TINY_SWEEP = ["-m", "seed=0,1", "collector.num_envs=4", "collector.frames_per_batch=32",
              "collector.init_random_frames=128", "train.eval_every_frames=100000", "train.eval_episodes=2",
              "train.compile_update=false", "collector.compile_dynamics=false", "train.max_frames=1000000",
              "train.stop_success_rate=2.0", "train.stop_return=1e9"]  # fmt: skip


def _descendants(pid: int) -> set[int]:
    """Every live process below `pid`, from /proc (children of children too)."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except (FileNotFoundError, ProcessLookupError):
                continue
            if fields[0] != "Z":
                parents[int(entry.name)] = int(fields[1])
    found, frontier = set(), {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


def _alive(pids: set[int]) -> set[int]:
    alive = set()
    for pid in pids:
        try:
            if (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z":
                alive.add(pid)
        except FileNotFoundError:
            pass
    return alive


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_a_sigkilled_sweep_takes_its_training_jobs_with_it(tmp_path):
    command = [sys.executable, "-m", "rip_torchrl.train", *TINY_SWEEP, f"hydra.sweep.dir={tmp_path / 'sweep'}"]
    launcher = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path)
    workers: set[int] = set()
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and not all((tmp_path / "sweep" / job / "train.log").is_file()
                                                       and (tmp_path / "sweep" / job / "train.log").stat().st_size
                                                       for job in ("0", "1")):  # fmt: skip
            time.sleep(0.5)
        workers = _descendants(launcher.pid)
        assert workers, "the sweep started no worker process"
        launcher.send_signal(signal.SIGKILL)
        launcher.wait(timeout=30)
        deadline = time.monotonic() + 30
        while _alive(workers) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not _alive(workers), f"processes outlived the killed sweep: {sorted(_alive(workers))}"
    finally:
        launcher.kill()
        for pid in _alive(workers):
            subprocess.run(["kill", "-9", str(pid)], check=False)
