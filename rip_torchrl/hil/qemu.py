"""Boot a firmware image in QEMU with its UART on a local TCP port: the `qemu` board's image on
`mps2-an386` (Cortex-M4F), the `stm32f4` board's own image on `netduinoplus2` (STM32F405, Cortex-M4F;
docs/firmware.md lists what that emulator does not model).

QEMU waits (`wait=on`) until the host connects, so nothing the firmware sends is lost; the host then waits
for the READY frame before sending anything, because bytes sent before the guest enables its UART are lost.
`-icount shift=0` makes the guest clock count instructions (1 ns each): deadlines and timeouts inside the
firmware then depend on the code, not on how busy this machine is.
"""

from __future__ import annotations

import shutil
import socket
import subprocess
from collections.abc import Sequence
from pathlib import Path

from rip_torchrl.hil.link import LinkError, SerialLink
from rip_torchrl.hil.protocol import Ready
from rip_torchrl.processes import die_with_parent

# board -> (QEMU machine, index of the firmware's UART among the machine's serial ports: netduinoplus2's
# first is USART1, the board talks on USART2)
MACHINES = {"qemu": ("mps2-an386", 0), "stm32f4": ("netduinoplus2", 1)}
QEMU_BINARY = "qemu-system-arm"
READY_TIMEOUT = 30.0  # s of wall clock: a guard against a firmware that never boots


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def qemu_command(elf: Path, port: int, extra: Sequence[str] = (), icount: bool = True,
                 board: str = "qemu") -> list[str]:  # fmt: skip
    """The exact QEMU command line for `board`'s image `elf` with its UART on 127.0.0.1:`port`."""
    if board not in MACHINES:
        raise ValueError(f"board = {board!r}: QEMU runs {', '.join(MACHINES)}")
    machine, uart = MACHINES[board]
    command = [QEMU_BINARY, "-machine", machine, "-nographic", "-monitor", "none"]
    command += ["-serial", "null"] * uart
    command += ["-serial", f"tcp:127.0.0.1:{port},server=on,wait=on,nodelay=on"]
    if icount:
        command += ["-icount", "shift=0"]
    return [*command, *extra, "-kernel", str(elf)]


class QemuFirmware:
    """A running QEMU with the firmware and the host's `SerialLink` to it (context manager).

    `ready` is the firmware's READY frame. `extra_args` go to QEMU (e.g. `-plugin` for counting); `board` is
    the board the image was built for (`MACHINES`).
    """

    def __init__(self, elf: str | Path, extra_args: Sequence[str] = (), icount: bool = True,
                 board: str = "qemu") -> None:  # fmt: skip
        self.elf = Path(elf)
        if not self.elf.is_file():
            raise FileNotFoundError(f"{self.elf}: no such firmware image (build it with `make firmware`)")
        with open(self.elf, "rb") as image:
            if image.read(4) != b"\x7fELF":
                raise LinkError(f"{self.elf}: not an ELF image (build one with `make firmware`)")
        if shutil.which(QEMU_BINARY) is None:
            raise LinkError(f"{QEMU_BINARY} not found (install it with `make toolchain`)")
        self.port = free_tcp_port()
        self.command = qemu_command(self.elf, self.port, extra_args, icount, board)
        self.process: subprocess.Popen | None = None
        self.link: SerialLink | None = None
        self.ready: Ready | None = None

    def start(self) -> QemuFirmware:
        self.process = subprocess.Popen(
            self.command,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            preexec_fn=die_with_parent,  # a killed host leaves no emulator running (or a firmware in RUN)
        )
        try:
            self.link = SerialLink.open(f"socket://127.0.0.1:{self.port}", connect_timeout=READY_TIMEOUT)
            self.ready = self.link.wait_for(Ready, READY_TIMEOUT, keep_others=False)
        except LinkError as error:
            output = self.stop()
            raise LinkError(f"{self.elf} in QEMU: {error}; QEMU said: {output.strip() or '(nothing)'}") from None
        return self

    def stop(self) -> str:
        """Close the link, end QEMU, and return what QEMU printed."""
        if self.link is not None:
            self.link.close()
            self.link = None
        output = ""
        if self.process is not None:
            if self.process.poll() is None:
                self.process.terminate()
            try:
                output = self.process.communicate(timeout=10)[0].decode(errors="replace")
            except subprocess.TimeoutExpired:
                self.process.kill()
                output = self.process.communicate()[0].decode(errors="replace")
            self.process = None
        return output

    def __enter__(self) -> QemuFirmware:
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.stop()


TRACE_POINTS = ("step_begin", "step_end", "policy_begin", "policy_end")


def symbol_addresses(elf: Path, names: Sequence[str]) -> dict[str, int]:
    """Addresses of the named functions in `elf` (arm-none-eabi-nm)."""
    listing = subprocess.run(["arm-none-eabi-nm", str(elf)], capture_output=True, text=True, check=True).stdout
    table = {parts[2]: int(parts[0], 16) for parts in map(str.split, listing.splitlines()) if len(parts) == 3}
    missing = [name for name in names if name not in table]
    if missing:
        raise LinkError(f"{elf}: no symbol {', '.join(missing)}")
    return {name: table[name] for name in names}


def instruction_counter_args(elf: Path, plugin: Path, out: Path) -> list[str]:
    """QEMU arguments loading firmware/tools/insn_count.c at the firmware's trace points (core/rip_trace.h)."""
    addresses = symbol_addresses(elf, [f"rip_trace_{point}" for point in TRACE_POINTS])
    keys = ",".join(f"{point}=0x{addresses[f'rip_trace_{point}']:x}" for point in TRACE_POINTS)
    return ["-plugin", f"{plugin},{keys},out={out}"]


def read_instruction_counts(path: Path) -> dict[str, list[int]]:
    """The plugin's output: instructions per measured interval, by name: 'step' (every control step),
    'policy' (every rip_policy_act call) and 'acting_step' (the steps that called the policy, i.e. in RUN)."""
    counts: dict[str, list[int]] = {"step": [], "policy": [], "acting_step": []}
    policy_called = False
    for line in Path(path).read_text().splitlines():
        name, value = line.split()
        counts[name].append(int(value))
        if name == "policy":
            policy_called = True
        elif policy_called:
            counts["acting_step"].append(int(value))
            policy_called = False
    return counts
