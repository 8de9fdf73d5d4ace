"""What every benchmark row carries (machine, date, commit) and the BENCHMARKS.md block rewrite."""

from __future__ import annotations

import datetime
import platform
import subprocess
from pathlib import Path

import torch


def machine() -> str:
    """Torch threads, `nproc` and the CPU model, e.g. '1 threads / nproc 2, AMD EPYC'."""
    model = next(
        (
            line.split(":", 1)[1].strip()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if "model name" in line
        ),
        platform.processor(),
    )
    cores = subprocess.check_output(["nproc", "--all"]).decode().strip()  # plain nproc honours OMP_NUM_THREADS
    return f"{torch.get_num_threads()} threads / nproc {cores}, {model}"


def today() -> str:
    return datetime.date.today().isoformat()


def commit() -> str:
    return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()


def replace_block(path: Path, name: str, rows: list[str]) -> None:
    """Rewrite the rows between `<!-- name:begin -->` and `<!-- name:end -->` (appended if absent)."""
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    text = path.read_text() if path.exists() else ""
    block = "\n".join([begin, *rows, end])
    if begin in text:
        text = text[: text.index(begin)] + block + text[text.index(end) + len(end) :]
    else:
        text += "\n" + block + "\n"
    tmp = path.with_suffix(".tmp")
    tmp.write_text(text)
    tmp.replace(path)
