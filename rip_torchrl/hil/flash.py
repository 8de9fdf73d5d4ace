"""`rip-flash`: build the firmware and flash it to a NUCLEO-F446RE with OpenOCD or pyOCD, or boot it in QEMU.

    rip-flash                                   # build stm32f4 (f32 policy), flash with OpenOCD over ST-LINK
    rip-flash --tool pyocd --precision q8       # int8 policy, flash with pyOCD
    rip-flash --dry-run                         # print the exact build and flash commands, run nothing
    rip-flash --target qemu --port 5555         # boot in QEMU; then: rip-monitor socket://127.0.0.1:5555

Positional arguments are Hydra overrides for the constants header (plant=..., env.sensors....).
"""

from __future__ import annotations

import argparse
import shlex
import shutil
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from rip_torchrl.config import key_values_as_options
from rip_torchrl.errors import RipError, quiet_on_broken_pipe
from rip_torchrl.hil.build import PRECISIONS, image_path, make_command, run_make
from rip_torchrl.hil.link import SerialLink
from rip_torchrl.hil.protocol import Board, Ready
from rip_torchrl.hil.qemu import READY_TIMEOUT, free_tcp_port, qemu_command

OPENOCD_BOARD = "board/st_nucleo_f4.cfg"  # ST-LINK/V2-1 + stm32f4x target, shipped with OpenOCD
PYOCD_TARGET = "stm32f446retx"  # not built into pyOCD: its CMSIS pack is installed once (`pyocd pack install`)
INSTALL_HINTS = {
    "openocd": "apt-get install openocd (or make toolchain)",
    "pyocd": "pip install pyocd (or make toolchain)",
}
# What each tool prints when no probe answers (OpenOCD 0.12 with ST-LINK, pyOCD 0.47 with -W).
NO_PROBE = {"openocd": ("open failed", "No ST-LINK", "unable to open"), "pyocd": ("No connected debug probes",)}


class FlashError(RipError, RuntimeError):
    """A flashing tool, its configuration or the probe is missing, or the tool failed: one line."""


def tool_path(tool: str) -> str:
    """The tool's executable: on PATH, or beside this Python (pyOCD installed in the project's venv)."""
    beside_python = Path(sys.executable).parent / tool
    found = shutil.which(tool) or (str(beside_python) if beside_python.is_file() else None)
    if found is None:
        raise FlashError(f"{tool} not found: install it ({INSTALL_HINTS[tool]}) or use --tool")
    return found


def flash_command(tool: str, elf: Path) -> list[str]:
    """The exact command that writes `elf` to the board, verifies it and resets the MCU."""
    if tool == "openocd":
        return ["openocd", "-f", OPENOCD_BOARD, "-c", f"program {elf} verify reset exit"]
    if tool == "pyocd":
        # -W: fail at once when no probe is connected instead of waiting for one
        return ["pyocd", "flash", "-W", "--target", PYOCD_TARGET, str(elf.with_suffix(".hex"))]
    raise FlashError(f"tool = {tool!r}: expected openocd or pyocd")


def check_tool(tool: str) -> None:
    """Before touching a board: the tool runs, and its board or target configuration exists in the installed
    version (OpenOCD resolves the board script and the interface and target scripts it sources; pyOCD knows
    the target without a download)."""
    executable = tool_path(tool)
    if tool == "openocd":
        result = subprocess.run([executable, "-f", OPENOCD_BOARD, "-c", "shutdown"], capture_output=True, text=True)
        if result.returncode != 0:
            errors = [line for line in result.stderr.splitlines() if "Error" in line] or ["(no error line)"]
            raise FlashError(f"OpenOCD cannot load {OPENOCD_BOARD} and the scripts it sources: {errors[0].strip()}")
    else:
        result = subprocess.run([executable, "list", "--targets"], capture_output=True, text=True)
        targets = {line.split()[0] for line in result.stdout.splitlines()[2:] if line.strip()}
        if PYOCD_TARGET not in targets:
            raise FlashError(
                f"pyOCD has no target {PYOCD_TARGET} installed: add its CMSIS pack once with "
                f"`pyocd pack install {PYOCD_TARGET}` (a download), or use --tool openocd"
            )


def run_flash(tool: str, elf: Path) -> None:
    """Flash `elf`; FlashError with one line when no probe answers or the tool fails."""
    command = [tool_path(tool), *flash_command(tool, elf)[1:]]
    print(" ".join(shlex.quote(part) for part in flash_command(tool, elf)), flush=True)
    result = subprocess.run(command, capture_output=True, text=True)
    output = result.stdout + result.stderr
    if result.returncode == 0:
        print(output.strip().splitlines()[-1] if output.strip() else f"{tool}: done")
        return
    if any(marker in output for marker in NO_PROBE[tool]):
        raise FlashError(f"no debug probe found ({tool}: {next(m for m in NO_PROBE[tool] if m in output)}): "
                         "connect the board's ST-LINK USB and check its udev permissions")  # fmt: skip
    errors = [line.strip() for line in output.splitlines() if "rror" in line] or [output.strip()[-200:]]
    raise FlashError(f"{tool} failed with exit status {result.returncode}: {errors[0]}")


def boot_qemu(elf: Path, port: int) -> None:
    """Boot `elf` in QEMU with UART0 on `port`, show its READY frame, then serve the port until QEMU exits."""
    command = qemu_command(elf, port)
    print(" ".join(shlex.quote(part) for part in command), flush=True)
    process = subprocess.Popen(command, stdin=subprocess.DEVNULL)
    try:
        with SerialLink.open(f"socket://127.0.0.1:{port}", connect_timeout=READY_TIMEOUT) as link:
            ready = link.wait_for(Ready, READY_TIMEOUT, keep_others=False)
        print(
            f"READY board={Board(ready.board).name} policy={'q8' if ready.policy_kind else 'f32'} "
            f"counts/rev={ready.counts_per_revolution} Ts={ready.period_us}us config=0x{ready.config_id:08x}"
        )
        print(f"serving on socket://127.0.0.1:{port} (rip-monitor socket://127.0.0.1:{port}); Ctrl-C stops QEMU",
              flush=True)  # fmt: skip
        process.wait()
    except KeyboardInterrupt:
        pass
    finally:
        if process.poll() is None:
            process.terminate()
            process.wait()


@quiet_on_broken_pipe
def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="rip-flash", description=__doc__.splitlines()[0])
    parser.add_argument("--target", choices=("stm32f4", "qemu"), default="stm32f4")
    parser.add_argument("--tool", choices=("openocd", "pyocd"), default="openocd")
    parser.add_argument("--precision", choices=PRECISIONS, default="f32")
    parser.add_argument("--policy-dir", type=Path, default=None,
                        help="default: the plant's shipped reference (export/reference for seed_rip), "
                        "else a random actor")  # fmt: skip
    parser.add_argument("--port", type=int, default=None, help="QEMU's TCP serial port (default: a free one)")
    parser.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    parser.add_argument(
        "--arm-encoder-sign",
        type=int,
        choices=(1, -1),
        default=1,
        help="-1: count the arm encoder the other way (a reversed channel; docs/hardware.md)",
    )
    parser.add_argument(
        "--pendulum-encoder-sign", type=int, choices=(1, -1), default=1, help="-1: the same for the pendulum encoder"
    )
    parser.add_argument("overrides", nargs="*", help="Hydra overrides for the constants header")
    args = parser.parse_args(key_values_as_options(argv, parser))
    signs = (args.arm_encoder_sign, args.pendulum_encoder_sign)
    try:
        elf = image_path(args.target, args.precision)
        goals = [args.target] if args.target == "qemu" else ["stm32f4"]
        build = make_command(goals, args.precision, args.policy_dir, args.overrides, signs)
        if args.target == "qemu":
            run = qemu_command(elf, args.port or free_tcp_port())
        else:
            run = flash_command(args.tool, elf)
        if args.dry_run:
            print(" ".join(shlex.quote(part) for part in build))
            print(" ".join(shlex.quote(part) for part in run))
            return
        if args.target == "stm32f4":
            check_tool(args.tool)
        print(run_make(goals, args.precision, args.policy_dir, args.overrides, signs).strip().splitlines()[-1])
        if args.target == "qemu":
            boot_qemu(elf, args.port or free_tcp_port())
            return
        run_flash(args.tool, elf)
    except (RipError, FileNotFoundError) as error:
        raise SystemExit(f"rip-flash: error: {error}") from None


if __name__ == "__main__":
    main()
