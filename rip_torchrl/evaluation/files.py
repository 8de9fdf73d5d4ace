"""Atomic outputs: a reader sees the old file (or set of files) or the complete new one, never a half-written
or mixed one."""

from __future__ import annotations

import contextlib
import ctypes
import errno
import json
import math
import os
import shutil
import sys
import tempfile
from collections.abc import Callable, Collection, Iterator, Sequence
from pathlib import Path
from typing import Any

from rip_torchrl.config import check_override_keys, dashed_options_as_overrides, plant_file_overrides
from rip_torchrl.errors import RipError
from rip_torchrl.processes import mark_launcher

_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary path next to `path` (same suffix, so writers that pick a format by extension work),
    renamed onto `path` when the block ends without an error and removed otherwise."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.stem}.tmp{path.suffix}")
    try:
        yield temporary
        with open(temporary, "rb+") as handle:
            os.fsync(handle.fileno())
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_directory(out: Path, owned: Collection[str]) -> Iterator[Path]:
    """A fresh staging directory beside `out` for a whole set of files, swapped in for `out` when the block
    ends without an error (and removed otherwise), so `out` always holds one complete set.

    `owned` names the entries the set consists of: entries of an existing `out` outside it (a README, a
    training run, evaluation results) are carried into the new directory as hard links; owned ones the new
    set does not write disappear with the old set. On Linux the swap is one `renameat2(RENAME_EXCHANGE)`; a
    process killed at any moment leaves the old set or the new one in `out`, and a staging directory that
    the next call removes. Elsewhere the swap is two renames, with an instant where `out` is missing.
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_staging(out)
    staging = out.with_name(f".{out.name}.staging-{os.getpid()}")
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir()
    try:
        yield staging
        if out.is_dir():
            for entry in out.iterdir():
                if entry.name not in owned and not (staging / entry.name).exists():
                    _link_copy(entry, staging / entry.name)
        _fsync_directory(staging)
        _swap_in(staging, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _remove_stale_staging(out: Path) -> None:
    """Staging directories of `out` left by a process that no longer runs."""
    for staging in out.parent.glob(f".{out.name}.staging-*"):
        pid = staging.name.rsplit("-", 1)[-1]
        if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            shutil.rmtree(staging, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _link_copy(source: Path, target: Path) -> None:
    if source.is_dir() and not source.is_symlink():
        shutil.copytree(source, target, symlinks=True, copy_function=_link_or_copy)
    else:
        _link_or_copy(source, target)


def _link_or_copy(source: str | Path, target: str | Path) -> None:
    if Path(source).is_symlink():
        os.symlink(os.readlink(source), target)
        return
    try:
        os.link(source, target)
    except OSError:
        shutil.copy2(source, target)


def _fsync_directory(directory: Path) -> None:
    for path in directory.iterdir():
        if path.is_file() and not path.is_symlink():
            with open(path, "rb") as handle:
                os.fsync(handle.fileno())


def _swap_in(staging: Path, out: Path) -> None:
    """`staging` becomes `out`; the old `out` (if any) ends at `staging`'s path."""
    if not out.exists():
        os.replace(staging, out)
        return
    if _exchange(staging, out):
        return
    old = out.with_name(f".{out.name}.old-{os.getpid()}")
    os.replace(out, old)
    os.replace(staging, out)
    os.replace(old, staging)


def _exchange(first: Path, second: Path) -> bool:
    """Atomically exchange two paths (Linux renameat2); False where the system or file system cannot."""
    renameat2 = getattr(ctypes.CDLL(None, use_errno=True), "renameat2", None)
    if renameat2 is None:
        return False
    result = renameat2(_AT_FDCWD, os.fsencode(first), _AT_FDCWD, os.fsencode(second), _RENAME_EXCHANGE)
    if result == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
        return False
    raise OSError(code, os.strerror(code), str(second))


def write_text(path: Path, text: str) -> None:
    with atomic_path(path) as temporary:
        temporary.write_text(text)


def write_json(path: Path, payload: Any) -> None:
    """JSON with NaN/inf written as null (strict JSON has no NaN)."""
    write_text(path, json.dumps(_finite_or_null(payload), indent=2) + "\n")


def _finite_or_null(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: _finite_or_null(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_null(item) for item in value]
    return value


class OutputError(RipError, OSError):
    """An output path that cannot be written."""


def check_can_write(path: Path, what: str) -> None:
    """OutputError (one line naming `what` and the reason) unless `path` can be created or replaced: the
    nearest existing folder at or above its parent is a writable directory. Checked before the work, so
    a bad output path costs no run."""
    path = Path(path).absolute()
    if path.exists() and not path.is_dir():
        raise OutputError(f"{what} = {path}: exists and is not a directory")
    folder = path.parent
    while not folder.exists():
        folder = folder.parent
    if not folder.is_dir():
        raise OutputError(f"{what} = {path}: cannot write there ({folder} is not a directory)")
    try:  # a real write: access() says yes to root in /proc or on a read-only mount
        tempfile.TemporaryDirectory(dir=folder, prefix=".rip_write_check_").cleanup()
    except OSError as error:
        raise OutputError(f"{what} = {path}: cannot write there ({folder}: {error.strerror})") from None


def run_hydra_cli(tool: str, hydra_main: Callable[[], None], config_name: str) -> None:
    """Run a Hydra app's decorated main as the `tool` command, its output directories checked first and a
    `plant=<file>.yaml` made a plant Hydra can select (`config.plant_file_overrides`) and `--seed 3` read as
    `seed=3` (`config.dashed_options_as_overrides`). Multirun workers end with this process
    (`processes.end_with_launcher`, which each tool's Hydra task calls first)."""
    mark_launcher()
    try:
        overrides = dashed_options_as_overrides(sys.argv[1:], tool)
        check_override_keys(overrides, config_name)
        sys.argv[1:] = plant_file_overrides(overrides)
        check_hydra_output_dirs(sys.argv[1:])
    except RipError as error:
        raise SystemExit(f"{tool}: error: {error}") from None
    hydra_main()


def check_hydra_output_dirs(argv: Sequence[str]) -> None:
    """`check_can_write` for a `hydra.run.dir=` or `hydra.sweep.dir=` on the command line, before Hydra creates
    it (Hydra's own failure there is a traceback)."""
    for argument in argv:
        for key in ("hydra.run.dir", "hydra.sweep.dir"):
            if argument.startswith(key + "="):
                check_can_write(Path(argument.split("=", 1)[1]), key)
