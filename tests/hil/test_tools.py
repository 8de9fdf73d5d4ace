"""The command-line tools: rip-flash (dry run; with the installed OpenOCD and pyOCD: a missing tool, board
script or target pack, and no probe, each one line; QEMU boot), rip-monitor (a port, QEMU),
rip-hil (the fault demo and a short run writing rip-eval's files)."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from rip_torchrl.evaluation.cli import compose_eval_config, evaluate
from rip_torchrl.evaluation.metrics import aggregate, episode_metrics
from rip_torchrl.evaluation.recording import Recording
from rip_torchrl.hil import cli, flash, monitor
from rip_torchrl.hil.build import default_policy_dir, image_path
from rip_torchrl.hil.constants import FirmwareConstants
from rip_torchrl.hil.qemu import free_tcp_port
from rip_torchrl.resources import reference_policy_dir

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
    flash.main(["--dry-run", "--arm-encoder-sign", "-1"])  # a reversed arm channel, fixed in the build
    build = capsys.readouterr().out.strip().splitlines()[0]
    assert " ARM_ENCODER_SIGN=-1 " in build and "PENDULUM_ENCODER_SIGN" not in build
    with pytest.raises(SystemExit):
        flash.main(["--dry-run", "--pendulum-encoder-sign", "2"])
    assert "argument --pendulum-encoder-sign: invalid choice: 2" in capsys.readouterr().err


@pytest.mark.skipif(not (reference_policy_dir("qube_servo2") / "rip_policy.h").is_file(), reason="not shipped")
def test_a_build_for_a_plant_with_its_own_reference_flies_that_reference(capsys):
    flash.main(["--dry-run", "plant=qube_servo2"])
    build = capsys.readouterr().out.strip().splitlines()[0]
    assert f" POLICY_DIR={reference_policy_dir('qube_servo2').resolve()} " in build
    assert default_policy_dir(["plant=qube_servo2"]) == reference_policy_dir("qube_servo2")
    flash.main(["--dry-run", "plant=seed_rip"])  # export/reference/: the Makefile's own default
    assert "POLICY_DIR" not in capsys.readouterr().out.strip().splitlines()[0]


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


def test_monitor_records_a_qemu_excitation_on_an_overridden_plant(qemu_image, tmp_path, capsys):
    """With --qemu the positional arguments are Hydra overrides (there is no port): the plant in the loop
    takes them, and the excitation's RECORD frames are saved as a recording."""
    path = tmp_path / "excitation.npz"
    monitor.main(["--qemu", "--excite", "prbs", "--excite-seconds", "0.5", "--steps", "120", "--record", str(path),
                  "plant.pendulum.damping=0.002"])  # fmt: skip
    recording = Recording.load(path)
    assert recording.length.tolist() == [120]
    assert np.abs(recording.arrays["voltage"][0, :5]) == pytest.approx(3.0, abs=0.1)  # the PRBS, the arm near 0
    assert (recording.arrays["voltage"][0, 100:] == 0).all()  # 0.5 s of signal, then IDLE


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


def qemu_children(pid: int) -> list[int]:
    """Pids of the qemu-system-arm processes whose parent is `pid` (from /proc)."""
    children = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as stat:
                parent = int(stat.read().rsplit(")", 1)[1].split()[1])
            with open(f"/proc/{entry}/cmdline", "rb") as cmdline:
                command = cmdline.read()
        except (FileNotFoundError, ProcessLookupError, IndexError):
            continue
        if parent == pid and b"qemu-system-arm" in command:
            children.append(int(entry))
    return children


def gone_within(pid: int, seconds: float) -> bool:
    """True once `pid` has exited (reaped or a zombie); a guard of `seconds` against waiting forever."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            with open(f"/proc/{pid}/stat") as stat:
                if stat.read().rsplit(")", 1)[1].split()[0] == "Z":
                    return True
        except FileNotFoundError:
            return True
        time.sleep(0.1)
    return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
@pytest.mark.parametrize("signal_number", [signal.SIGKILL, signal.SIGTERM])
def test_a_host_killed_mid_run_takes_its_emulator_with_it(qemu_image, signal_number):
    host = subprocess.Popen([sys.executable, "-m", "rip_torchrl.hil.cli", "--episodes", "50", "--steps", "50",
                             "--elf", str(qemu_image)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert host.stdout.readline().startswith("episode 0:"), "rip-hil did not run its first episode"
        (emulator,) = qemu_children(host.pid)
        host.send_signal(signal_number)
        host.wait(timeout=60)
        assert gone_within(emulator, 30), f"qemu-system-arm {emulator} outlived rip-hil ({signal_number.name})"
    finally:
        host.kill()
        host.wait()
    if signal_number == signal.SIGTERM:
        assert host.returncode != 0
        assert host.stderr.read().strip().splitlines()[-1] == "rip-hil: stopped (SIGTERM)"


@pytest.mark.parametrize(("arguments", "message"), [
    (["--steps", "0"], "argument --steps: 0 is not a whole number >= 1"),
    (["--episodes", "0"], "argument --episodes: 0 is not a whole number >= 1"),
    (["--episodes", "-1"], "argument --episodes: -1 is not a whole number >= 1"),
])  # fmt: skip
def test_hil_counts_below_one_are_refused_before_anything_runs(arguments, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(arguments)
    assert exit_info.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == f"rip-hil: error: {message}"


def test_hil_refuses_a_file_that_is_not_a_firmware_image_at_once(tmp_path):
    junk = tmp_path / "firmware.elf"
    junk.write_text("not an image")
    expected = rf"rip-hil: error: {junk}: not an ELF image \(build one with `make firmware`\)"
    with pytest.raises(SystemExit, match=expected):
        cli.main(["--elf", str(junk)])


def test_hil_checks_its_output_directory_before_the_episodes(qemu_image, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(SystemExit, match=rf"rip-hil: error: --out {blocker / 'hil'}: cannot write there"):
        cli.main(["--episodes", "1", "--elf", str(qemu_image), "--out", str(blocker / "hil")])


def test_a_policy_directory_with_spaces_is_refused_naming_it(tmp_path):
    spaced = tmp_path / "my policy"
    spaced.mkdir()
    (spaced / "rip_policy.h").write_text("")
    with pytest.raises(SystemExit, match=r"policy_dir = .*my policy: make cannot build from a path with spaces"):
        cli.main(["--policy-dir", str(spaced)])


def test_rip_eval_of_a_firmware_recording_gives_the_metrics_of_the_run_it_recorded(qemu_image, tmp_path):
    """rip-hil --record in QEMU, then rip-eval recording=: every metric equals rip-eval's metrics of the same
    simulated run seen through the encoders (the angles the firmware measured, the voltages it commanded)."""
    out, record = tmp_path / "hil", tmp_path / "recording.npz"
    cli.main(["--episodes", "2", "--steps", "700", "--elf", str(qemu_image), "--out", str(out),
              "--record", str(record)])  # fmt: skip
    summary = evaluate(compose_eval_config([f"recording={record}", "plots.trajectories=false"]), tmp_path / "eval")
    assert json.loads((tmp_path / "eval" / "metrics.json").read_text())["policy"] == "recording"
    simulated = np.load(out / "trajectories.npz")
    states = torch.from_numpy(simulated["states"][:, :700])
    sensors = FirmwareConstants.from_config(cli.firmware_config()).sensors
    measured = states.clone()
    measured[..., :2] = sensors.measure_angles(states[..., :2], torch.Generator())
    reference = aggregate(episode_metrics(measured, torch.from_numpy(simulated["voltages"][:, :699]), 0.005))
    assert summary["success"]["rate"] == reference["success"]["rate"] == 1.0
    # The recording holds the angles as the firmware computes them, in float32 (a few ulps: 1e-6 relative).
    for name, values in reference.items():
        for statistic, value in values.items():
            recorded = summary[name][statistic]
            same = math.isclose(recorded, value, rel_tol=1e-6, abs_tol=1e-6)
            assert (math.isnan(value) and math.isnan(recorded)) or same, (name, statistic, recorded, value)


@pytest.mark.parametrize("arguments", [["--port", "/dev/no_such_port"], ["/dev/no_such_port"]])
def test_monitor_takes_the_port_as_rip_hil_does_and_names_one_it_cannot_open(arguments):
    with pytest.raises(SystemExit, match=r"^rip-monitor: error: cannot open serial link '/dev/no_such_port'"):
        monitor.main(arguments)
