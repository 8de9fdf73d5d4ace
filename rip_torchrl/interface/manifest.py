"""The export set's manifest (`manifest.json`, written last by rip-export): every file of the set with its
size and sha256. A build that takes a policy from an export directory checks the files it uses against
it, so a set mixed by hand, or edited after the export, is never flashed.

    python -m rip_torchrl.interface.manifest <policy dir> rip_policy.h rip_policy_f32.c
"""

from __future__ import annotations

import argparse
import hashlib
import json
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


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Check files of an export set against its manifest.json.")
    parser.add_argument("directory", type=Path)
    parser.add_argument("names", nargs="+")
    args = parser.parse_args(argv)
    problems = mismatches(args.directory, args.names)
    for problem in problems:
        print(f"policy check: {problem}", file=sys.stderr)
    if problems:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
