"""The C compilers: host gcc (shared libraries for ctypes) and arm-none-eabi-gcc (Cortex-M4 flash/RAM)."""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

from rip_torchrl.errors import RipError

WARNING_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")
# Parity builds: no fused multiply-add, so each float product is rounded as PyTorch's is.
HOST_FLAGS = (*WARNING_FLAGS, "-O2", "-ffp-contract=off", "-fPIC", "-shared")
CORTEX_M4_FLAGS = ("-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-mthumb")
ARM_OPTIMIZATION = ("-O3", "-funroll-loops")


class ToolchainError(RipError, RuntimeError):
    """A compiler is missing or rejected a source file."""


def find_tool(name: str) -> str:
    path = shutil.which(name)
    if path is None:
        raise ToolchainError(f"{name}: not found on PATH (Debian: apt-get install gcc-arm-none-eabi / gcc)")
    return path


def run_compiler(command: Sequence[str], source: Path) -> None:
    """Run a compiler command; its diagnostics become the error message when it fails."""
    result = subprocess.run(list(command), capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise ToolchainError(f"{source}: {' '.join(command)} failed:\n{result.stderr.strip()}")


def build_shared_library(source: Path, output: Path, compiler: str = "gcc", prototypes: Path | None = None) -> None:
    """`source` (with its directory on the include path) -> a shared library, warnings as errors. With
    `prototypes` (a header) included ahead of the source, a definition of another signature fails to compile."""
    source = Path(source)
    forced = ["-include", str(prototypes)] if prototypes is not None else []
    command = [find_tool(compiler), *HOST_FLAGS, f"-I{source.parent}", *forced, str(source), "-o", str(output), "-lm"]
    run_compiler(command, source)


@dataclass(frozen=True)
class FootprintReport:
    """Section sizes (bytes) of one object file for the Cortex-M4, from arm-none-eabi-size -A."""

    flags: str
    text: int  # code
    rodata: int  # const arrays: the weights
    data: int
    bss: int
    stack: int  # bytes of rip_policy_act's frame, from -fstack-usage

    @property
    def flash(self) -> int:
        return self.text + self.rodata + self.data

    @property
    def ram(self) -> int:
        """Static RAM plus the stack frame of one call."""
        return self.data + self.bss + self.stack

    def as_dict(self) -> dict[str, int | str]:
        return {**asdict(self), "flash": self.flash, "ram": self.ram}


def cortex_m4_footprint(source: Path, optimization: Sequence[str] = ARM_OPTIMIZATION) -> FootprintReport:
    """Compile `source` for the Cortex-M4 (warnings as errors) and measure its sections."""
    source = Path(source)
    compiler, size_tool = find_tool("arm-none-eabi-gcc"), find_tool("arm-none-eabi-size")
    flags = [*WARNING_FLAGS, *CORTEX_M4_FLAGS, *optimization]
    with tempfile.TemporaryDirectory(prefix="rip_export_arm_") as scratch:
        obj = Path(scratch) / (source.stem + ".o")
        command = [compiler, *flags, "-fstack-usage", f"-I{source.parent}", "-c", str(source), "-o", str(obj)]
        run_compiler(command, source)
        listing = subprocess.run([size_tool, "-A", str(obj)], capture_output=True, text=True, check=True).stdout
        sections: dict[str, int] = {}
        for line in listing.splitlines():
            fields = line.split()
            if len(fields) >= 2 and fields[0].startswith(".") and fields[1].isdigit():
                group = next((g for g in ("text", "rodata", "data", "bss") if fields[0].startswith(f".{g}")), None)
                if group is not None:
                    sections[group] = sections.get(group, 0) + int(fields[1])
        stack = 0
        for line in obj.with_suffix(".su").read_text().splitlines():
            if ":rip_policy_act\t" in line:
                stack = int(line.split("\t")[1])
    return FootprintReport(
        flags=" ".join(flags),
        text=sections.get("text", 0),
        rodata=sections.get("rodata", 0),
        data=sections.get("data", 0),
        bss=sections.get("bss", 0),
        stack=stack,
    )
