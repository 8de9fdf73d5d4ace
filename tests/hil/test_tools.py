"""The command-line tools: rip-flash (dry run; with the installed OpenOCD and pyOCD: a missing tool, board
script or target pack, and no probe, each one line; QEMU boot), rip-monitor (a port, QEMU),
rip-hil (the fault demo and a short run writing rip-eval's files)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from rip_torchrl.hil import cli, flash, monitor
from rip_torchrl.hil.build import image_path
from rip_torchrl.hil.qemu import free_tcp_port

BIN = f"{sys.prefix}/bin"


def test_flash_dry_run_prints_the_exact_commands(capsys):
    flash.main(["--dry-run"])
    build, program = capsys.readouterr().out.strip().splitlines()
    assert build.startswith("make ") and "PRECISION=f32" in build and build.endswith(" stm32f4")
    elf = image_path("stm32f4", "f32")
    assert program == f"openocd -f board/st_nucleo_f4.cfg -c 'program {elf} verify reset exit'"
    flash.main(["--dry-run", "--tool", "pyocd", "--precision", "q8"])
    program = capsys.readouterr().out.strip().splitlines()[1]
    assert program == f"pyocd flash -W --target stm32f446retx {image_path('stm32f4', 'q8', '.hex')}"
    flash.main(["--dry-run", "--target", "qemu", "--port", "5555"])
    program = capsys.readouterr().out.strip().splitlines()[1]
    assert "tcp:127.0.0.1:5555,server=on,wait=on,nodelay=on" in program and "mps2-an386" in program


@pytest.mark.parametrize("tool", ["openocd", "pyocd"])
def test_flash_without_the_flasher_is_a_clear_error(monkeypatch, tool):
    which = flash.shutil.which
    monkeypatch.setattr(flash.shutil, "which", lambda name: None if name == tool else which(name))
    monkeypatch.setattr(flash.sys, "executable", "/nonexistent/bin/python")
    with pytest.raises(SystemExit, match=f"^rip-flash: error: {tool} not found: install it"):
        flash.main(["--target", "stm32f4", "--tool", tool])


def test_flash_openocd_loads_its_board_scripts_and_names_a_missing_one(monkeypatch):
    flash.check_tool("openocd")  # the installed OpenOCD resolves board/st_nucleo_f4.cfg and what it sources
    monkeypatch.setattr(flash, "OPENOCD_BOARD", "board/no_such_board.cfg")
    with pytest.raises(flash.FlashError, match=r"cannot load board/no_such_board\.cfg.*Can.t find board/no_such_board"):
        flash.check_tool("openocd")


def test_flash_pyocd_without_the_target_pack_prints_the_pack_step():
    targets = subprocess.run([flash.tool_path("pyocd"), "list", "--targets"], capture_output=True, text=True).stdout
    if flash.PYOCD_TARGET in targets:
        pytest.skip("this machine has the stm32f446retx pack installed")
    with pytest.raises(flash.FlashError, match="add its CMSIS pack once with `pyocd pack install stm32f446retx`"):
        flash.check_tool("pyocd")


@pytest.mark.parametrize("tool", ["openocd", "pyocd"])
def test_flash_without_a_probe_is_one_line(monkeypatch, capsys, tool):
    monkeypatch.setattr(flash, "PYOCD_TARGET", "stm32f429xi")  # a built-in target: the probe is what is missing
    with pytest.raises(SystemExit) as exit_info:
        flash.main(["--target", "stm32f4", "--tool", tool])
    message = str(exit_info.value)
    assert message.startswith(f"rip-flash: error: no debug probe found ({tool}: ") and "\n" not in message


def test_flash_qemu_boots_and_monitor_talks_to_it(qemu_image):
    port = free_tcp_port()
    # Its own process group, signalled as a whole below: what a terminal's Ctrl-C does (QEMU gets it too).
    process = subprocess.Popen([f"{BIN}/rip-flash", "--target", "qemu", "--port", str(port)],
                               stdout=subprocess.PIPE, text=True, start_new_session=True)  # fmt: skip
    try:
        lines = []
        while not lines or not lines[-1].startswith("serving on"):
            line = process.stdout.readline()
            assert line, f"rip-flash ended early: {lines}"
            lines.append(line.strip())
        assert any(line.startswith("READY board=QEMU") for line in lines), lines
        result = subprocess.run([f"{BIN}/rip-monitor", f"socket://127.0.0.1:{port}", "--duration", "1"],
                                capture_output=True, text=True, timeout=120)  # fmt: skip
        assert result.returncode == 0, result.stderr
        assert "# STATUS state=IDLE" in result.stdout and "accepted=1" in result.stdout
    finally:
        os.killpg(process.pid, signal.SIGINT)
        try:
            process.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            raise


def test_monitor_streams_a_qemu_episode(qemu_image, tmp_path, capsys):
    arguments = ["--qemu", "--steps", "40", "--plot-every", "0.2"]
    monitor.main([*arguments, "--csv", str(tmp_path / "t.csv"), "--plot", str(tmp_path / "t.png")])
    rows = (tmp_path / "t.csv").read_text().strip().splitlines()
    assert rows[0].split(",") == list(monitor.COLUMNS)
    table = np.array([row.split(",") for row in rows[1:]], dtype=float)
    assert table.shape == (40, len(monitor.COLUMNS))
    assert (table[:, 0] == np.arange(40)).all() and (table[:, 1] == 1).all()  # steps 0..39 in RUN
    assert (tmp_path / "t.png").stat().st_size > 10_000


def test_hil_fault_demo(qemu_image, capsys):
    cli.main(["--fault-demo", "--elf", str(qemu_image)])
    out = capsys.readouterr().out
    assert "FAULT <Fault.ARM_LIMIT: 1>" in out and "max |voltage| since 0 V" in out


def test_hil_run_writes_rip_eval_files(qemu_image, tmp_path, capsys):
    cli.main(["--episodes", "2", "--steps", "60", "--elf", str(qemu_image), "--out", str(tmp_path)])
    payload = json.loads((tmp_path / "metrics.json").read_text())
    assert payload["episodes"] == 2 and len(payload["per_episode"]) == 2
    assert payload["link"]["dropped"] == 0
    arrays = np.load(tmp_path / "trajectories.npz")
    assert arrays["states"].shape == (2, 61, 5) and arrays["observations"].shape == (2, 60, 7)
    # The resets are rip-eval's for the same seed.
    expected = cli.seeded_resets(cli.firmware_config(), 2, 0).numpy()
    assert np.allclose(arrays["states"][:, 0], expected)


def test_hil_bad_config_and_bad_image_are_clear_errors(tmp_path):
    with pytest.raises(SystemExit, match="Could not find 'plant/nope'"):
        cli.main(["plant=nope"])
    with pytest.raises(SystemExit, match="no such firmware image"):
        cli.main(["--elf", str(tmp_path / "missing.elf")])
    with pytest.raises(SystemExit, match=r"env\.sensors\.counts_per_revolution = 0"):
        cli.main(["env.sensors.counts_per_revolution=0"])
