"""The export set's manifest (`manifest.json`, written last by rip-export): every file of the set with its
size and sha256. A build that takes a policy from an export directory checks the files it uses against
it, so a set mixed by hand, or edited after the export, is never flashed. With `--constants`, the build's
generated rip_constants.h, it also checks that the policy was exported for the control period and the volts
per unit action the firmware will fly it with (the firmware scales an action by its constants' voltage).

    python -m rip_torchrl.interface.manifest <policy dir> rip_policy.h rip_policy_f32.c [--constants <header>]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
import struct
import sys
from collections.abc import Sequence
from pathlib import Path

MANIFEST_NAME = "manifest.json"


def sha256_of(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def mismatches(directory: Path, names: Sequence[str]) -> list[str]:
    """One line per file of `names` that `directory`'s manifest does not list with its present sha256
    (none when they all match); a directory without a manifest is one line too."""
    directory = Path(directory)
    manifest_path = directory / MANIFEST_NAME
    try:
        files = json.loads(manifest_path.read_text())["files"]
    except FileNotFoundError:
        return [f"{manifest_path}: no manifest: export the policy with rip-export (or use POLICY_DIR of one)"]
    except (json.JSONDecodeError, KeyError, TypeError) as error:
        return [f"{manifest_path}: not a rip-export manifest ({type(error).__name__}: {error})"]
    problems = []
    for name in names:
        path = directory / name
        expected = files.get(name, {}).get("sha256") if isinstance(files, dict) else None
        if expected is None:
            problems.append(f"{path}: not listed in {MANIFEST_NAME}")
        elif not path.is_file():
            problems.append(f"{path}: missing (listed in {MANIFEST_NAME})")
        elif (actual := sha256_of(path)) != expected:
            problems.append(f"{path}: sha256 {actual[:12]}... differs from {MANIFEST_NAME}'s {expected[:12]}...: "
                            "the export set is mixed or was edited; export it again with rip-export")  # fmt: skip
    return problems


def header_defines(header: str) -> dict[str, str]:
    """`#define NAME VALUE` lines of a generated header, as {NAME: VALUE} (VALUE as written: `5.e-03f`)."""
    return dict(re.findall(r"^#define (\w+) (\S+)", header, flags=re.MULTILINE))


def _float32(literal: str) -> float:
    return struct.unpack("f", struct.pack("f", float(literal.rstrip("fF"))))[0]


def constants_mismatch(directory: Path, constants_header: Path) -> str | None:
    """A line when the policy in `directory` was exported for another control period or voltage per unit
    action than `constants_header` (the firmware's rip_constants.h) flies it with, else None."""
    manifest_path = Path(directory) / MANIFEST_NAME
    try:
        source = json.loads(manifest_path.read_text())["source"]
        policy = source["plant"], _float32(source["period_s"]), _float32(source["voltage_scale"])
    except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as error:
        return f"{manifest_path}: no source plant, period_s and voltage_scale ({type(error).__name__}: {error})"
    defines = header_defines(Path(constants_header).read_text())
    firmware = (
        defines["RIP_PLANT_NAME"].strip('"'),
        _float32(defines["RIP_PERIOD_S"]),
        _float32(defines["RIP_MAX_VOLTAGE_V"]),
    )
    if policy[1:] == firmware[1:]:
        return None
    return (f"{manifest_path}: exported for plant {policy[0]} (period {policy[1]:g} s, {policy[2]:g} V per unit "
            f"action), the firmware's constants are for plant {firmware[0]} (period {firmware[1]:g} s, "
            f"{firmware[2]:g} V): export the policy for this plant, or build with its POLICY_DIR")  # fmt: skip


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Check files of an export set against its manifest.json.")
    parser.add_argument("directory", type=Path)
    parser.add_argument("names", nargs="+")
    parser.add_argument("--constants", type=Path, help="the firmware's generated rip_constants.h")
    args = parser.parse_args(argv)
    problems = mismatches(args.directory, args.names)
    if not problems and args.constants is not None:
        problems = [problem] if (problem := constants_mismatch(args.directory, args.constants)) else []
    for problem in problems:
        print(f"policy check: {problem}", file=sys.stderr)
    if problems:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
