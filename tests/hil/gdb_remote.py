"""A minimal client of QEMU's gdbstub (GDB remote serial protocol): read and write the guest's memory and
registers, stop at an address, continue. Enough to inject a fault into a running firmware and read the core
registers the emulator models (NVIC, SCB), without a gdb binary."""

from __future__ import annotations

import socket
import subprocess
import time
from pathlib import Path

from rip_torchrl.hil.qemu import QemuFirmware, free_tcp_port, symbol_addresses


class GdbRemote:
    def __init__(self, port: int, timeout: float = 10.0) -> None:
        give_up = time.monotonic() + timeout
        while True:
            try:
                self.socket = socket.create_connection(("127.0.0.1", port), timeout=timeout)
                break
            except ConnectionRefusedError:
                if time.monotonic() > give_up:
                    raise
                time.sleep(0.05)
        self.buffer = b""
        self.request("?")  # attaching halts the guest; the reply is the stop reason

    def _packet(self) -> str:
        while True:
            start = self.buffer.find(b"$")
            end = self.buffer.find(b"#", start)
            if start >= 0 and end >= 0 and len(self.buffer) >= end + 3:
                data = self.buffer[start + 1 : end]
                self.buffer = self.buffer[end + 3 :]
                self.socket.sendall(b"+")
                return data.decode()
            chunk = self.socket.recv(4096)
            if not chunk:
                raise ConnectionError("gdbstub closed the connection")
            self.buffer += chunk

    def _send(self, data: str) -> None:
        checksum = sum(data.encode()) % 256
        self.socket.sendall(f"${data}#{checksum:02x}".encode())

    def request(self, data: str) -> str:
        """Send a packet and return its reply; stop notifications (`T..`, `S..`, which QEMU may send more
        than once when it halts) answer only `?`."""
        self._send(data)
        while True:
            reply = self._packet()
            if data == "?" or not reply.startswith(("T", "S")):
                return reply

    def read_memory(self, address: int, length: int) -> bytes:
        return bytes.fromhex(self.request(f"m{address:x},{length:x}"))

    def write_memory(self, address: int, data: bytes) -> None:
        reply = self.request(f"M{address:x},{len(data):x}:{data.hex()}")
        if reply != "OK":
            raise RuntimeError(f"gdbstub refused to write {address:#x}: {reply!r}")

    def core_registers(self) -> list[int]:
        """r0-r15 (QEMU's `g` reply starts with them, 32 bits little-endian each)."""
        reply = self.request("g")
        return [int.from_bytes(bytes.fromhex(reply[8 * i : 8 * i + 8]), "little") for i in range(16)]

    def write_core_registers(self, updates: dict[int, int]) -> None:
        """Set some of r0-r15 (QEMU's stub has no `P` for them: read all with `g`, write back with `G`)."""
        reply = self.request("g")
        for number, value in updates.items():
            reply = reply[: 8 * number] + value.to_bytes(4, "little").hex() + reply[8 * number + 8 :]
        if self.request(f"G{reply}") != "OK":
            raise RuntimeError("gdbstub refused the register write")

    def interrupt(self) -> None:
        """Halt the running guest (Ctrl-C on the wire) and wait for its stop reply."""
        self.socket.sendall(b"\x03")
        self._packet()

    def run_to(self, address: int) -> None:
        """Continue until the core reaches `address` (a Thumb breakpoint there, removed once hit)."""
        if self.request(f"Z0,{address & ~1:x},2") != "OK":
            raise RuntimeError(f"gdbstub refused a breakpoint at {address:#x}")
        self._send("c")
        while not self._packet().startswith(("T", "S")):
            pass
        self.request(f"z0,{address & ~1:x},2")

    def resume(self) -> None:
        """Continue the guest (no reply until it stops again)."""
        self._send("c")

    def close(self) -> None:
        self.socket.close()


def boot_with_gdbstub(image: Path, board: str, log_path: Path) -> tuple[QemuFirmware, GdbRemote]:
    """`image` booted on `board` with QEMU's gdbstub attached (the guest halted) and its log of unimplemented
    device writes in `log_path`."""
    gdb_port = free_tcp_port()
    qemu_args = ["-gdb", f"tcp:127.0.0.1:{gdb_port}", "-d", "unimp", "-D", str(log_path)]
    firmware = QemuFirmware(image, board=board, extra_args=qemu_args)
    firmware.start()
    return firmware, GdbRemote(gdb_port)


def assemble(source: str, tmp_path: Path, elf: Path) -> bytes:
    """Thumb machine code for `source` (interrupts enabled first, an endless loop after), position-independent;
    `_sstack` is the firmware's."""
    sstack = symbol_addresses(elf, ["_sstack"])["_sstack"]
    (tmp_path / "trigger.s").write_text(
        f".syntax unified\n.thumb\n.set _sstack, {sstack:#x}\ncpsie i\n{source}\n1: b 1b\n.ltorg\n"
    )
    source_file, obj, binary = tmp_path / "trigger.s", tmp_path / "trigger.o", tmp_path / "trigger.bin"
    subprocess.run(["arm-none-eabi-as", "-mcpu=cortex-m4", "-mthumb", "-o", obj, source_file], check=True)
    subprocess.run(["arm-none-eabi-objcopy", "-O", "binary", obj, binary], check=True)
    return binary.read_bytes()
