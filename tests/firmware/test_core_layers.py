"""The portable core's units depend on each other one way: compiled one by one, no unit needs a symbol of a
unit that needs one of its own (directly or around a longer loop). Symbols of the policy and of the board
(the HAL) are outside the core and do not count."""

from __future__ import annotations

import re
import subprocess

from rip_torchrl.resources import FIRMWARE_BUILD_DIR, FIRMWARE_DIR
from tests.test_imports import cycles

CORE = sorted((FIRMWARE_DIR / "core").glob("*.c"))
SYMBOL = re.compile(r"^\s*(?:[0-9a-f]+\s+)?([A-Za-z])\s+(\S+)$")


def _symbols(obj) -> tuple[set[str], set[str]]:
    """(defined, undefined) external symbols of an object file, by `nm`."""
    defined, undefined = set(), set()
    for line in subprocess.run(["nm", str(obj)], capture_output=True, text=True, check=True).stdout.splitlines():
        match = SYMBOL.match(line)
        if match:
            kind, name = match.groups()
            if kind == "U":
                undefined.add(name)
            elif kind.isupper():
                defined.add(name)
    return defined, undefined


def test_no_core_unit_depends_on_itself_through_another(firmware_builds, policy_dir, tmp_path):
    generated = FIRMWARE_BUILD_DIR / "generated" / "4294967295"  # CONFIG="" (firmware/Makefile's CONFIG_KEY)
    symbols = {}
    for source in CORE:
        obj = tmp_path / f"{source.stem}.o"
        subprocess.run(["cc", "-std=c11", "-O2", "-c", "-I", str(FIRMWARE_DIR / "core"), "-I", str(generated),
                        "-I", str(policy_dir), "-o", str(obj), str(source)], check=True)  # fmt: skip
        symbols[source.stem] = _symbols(obj)
    assert len(symbols) >= 5 and "rip_trace" in symbols
    graph = {
        unit: {other for other, (defined, _) in symbols.items() if other != unit and defined & undefined}
        for unit, (_, undefined) in symbols.items()
    }
    assert "rip_trace" in graph["rip_control"] and "rip_control" in graph["rip_app"], graph
    assert cycles(graph) == [], graph
