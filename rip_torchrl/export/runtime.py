"""Exported policies as callables for closed-loop validation: numpy float32 [N, 7] -> float32 [N, 1] in [-1, 1].

- `OnnxActor(path)`: an ONNX file (`actor.onnx`, or the QDQ `actor_int8_qdq.onnx`) through onnxruntime.
- `Int8Actor(path)`: the numpy integer reference of the int8 model (`actor_int8.json`, or the export
  directory holding it); bit-exact with `rip_policy_q8.c`.
- `CActor(c_source_path)`: a generated C file (`rip_policy_f32.c` or `rip_policy_q8.c`, with
  `rip_policy.h` beside it) compiled by host gcc into a cached shared library and called through ctypes.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import signal
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import onnxruntime

from rip_torchrl.errors import RipError
from rip_torchrl.export.c_codegen import HEADER_NAME
from rip_torchrl.export.int8.scheme import QuantizedMLP
from rip_torchrl.export.toolchain import HOST_FLAGS, build_shared_library
from rip_torchrl.interface.observation import OBSERVATION_DIM

INT8_MODEL_NAME = "actor_int8.json"
CACHE_DIR_ENV = "RIP_TORCHRL_CACHE"  # where CActor keeps its compiled libraries (default: the temp dir)


def observation_batch(observation: np.ndarray) -> np.ndarray:
    """A C-contiguous float32 [N, 7] copy-or-view, or a ValueError naming the shape."""
    batch = np.ascontiguousarray(observation, dtype=np.float32)
    if batch.ndim != 2 or batch.shape[1] != OBSERVATION_DIM:
        raise ValueError(f"observation must be float32 [N, {OBSERVATION_DIM}], got shape {list(batch.shape)}")
    return batch


def _existing_file(path: str | Path, what: str) -> Path:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such {what}")
    return path


class OnnxActor:
    """An exported ONNX actor run by onnxruntime on the CPU, one thread."""

    def __init__(self, path: str | Path) -> None:
        self.path = _existing_file(path, "ONNX file")
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = 1
        options.inter_op_num_threads = 1
        self.session = onnxruntime.InferenceSession(str(self.path), options, providers=["CPUExecutionProvider"])
        inputs = [i.name for i in self.session.get_inputs()]
        outputs = [o.name for o in self.session.get_outputs()]
        if inputs != ["observation"] or outputs != ["action"]:
            raise ValueError(f"{self.path}: expected input 'observation', output 'action'; got {inputs} -> {outputs}")
        self.metadata: dict[str, str] = dict(self.session.get_modelmeta().custom_metadata_map)

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        (action,) = self.session.run(["action"], {"observation": observation_batch(observation)})
        return np.asarray(action, dtype=np.float32)


class Int8Actor:
    """The integer reference model (`QuantizedMLP.act`) loaded from `actor_int8.json` or its export directory."""

    def __init__(self, path: str | Path) -> None:
        path = Path(path)
        self.path = path / INT8_MODEL_NAME if path.is_dir() else path
        self.model = QuantizedMLP.load(self.path)

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        return self.model.act(observation_batch(observation))


class CPolicyError(RipError, RuntimeError):
    """A C policy crashed or hung when first called in a child process."""


PROBE_TIMEOUT_S = 60.0  # a guard against a policy that never returns, not a measurement
# Run in a child: load the library, call it on every row of the probe batch (stdin, float32 [N, dim]).
_PROBE = """
import ctypes, sys
library = ctypes.CDLL(sys.argv[1])
act = library.rip_policy_act
act.argtypes, act.restype = [ctypes.c_void_p], ctypes.c_float
data = sys.stdin.buffer.read()
row = 4 * int(sys.argv[2])
buffer = ctypes.create_string_buffer(data, len(data))
for offset in range(0, len(data), row):
    act(ctypes.addressof(buffer) + offset)
"""


def probe_observations(rows_per_kind: int = 64, seed: int = 0) -> np.ndarray:
    """float32 [N, OBSERVATION_DIM]: zeros, the bounds' corners, and random rows over the ranges a policy sees
    (unit sin/cos and actions, velocities to +-50 rad/s) and far beyond them (+-1e6)."""
    generator = np.random.default_rng(seed)
    typical = generator.uniform(-1.0, 1.0, (rows_per_kind, OBSERVATION_DIM))
    typical[:, [2, 5]] *= 50.0
    extreme = generator.uniform(-1e6, 1e6, (rows_per_kind, OBSERVATION_DIM))
    corners = np.array([np.full(OBSERVATION_DIM, sign) for sign in (-1.0, 1.0)])
    return np.concatenate([np.zeros((1, OBSERVATION_DIM)), corners, typical, extreme]).astype(np.float32)


def probe_in_child(library_path: Path, source: Path) -> None:
    """Call the compiled policy on `probe_observations()` in a child process first: a crash there (a foreign
    C file that segfaults) is a CPolicyError naming the source and the signal, not the end of the caller."""
    try:
        command = [sys.executable, "-c", _PROBE, str(library_path), str(OBSERVATION_DIM)]
        probes = probe_observations().tobytes()
        result = subprocess.run(command, input=probes, capture_output=True, timeout=PROBE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise CPolicyError(f"{source}: the policy did not return within {PROBE_TIMEOUT_S:.0f} s on the probe "
                           "observations (run in a child process)") from None  # fmt: skip
    if result.returncode < 0:
        name = signal.Signals(-result.returncode).name
        raise CPolicyError(f"{source}: the policy crashed ({name}) on a probe observation (run in a child process "
                           "before it is loaded here)")  # fmt: skip
    if result.returncode != 0:
        raise CPolicyError(f"{source}: the probe of its compiled library failed: {result.stderr.decode()[-500:]}")


def _check_private(path: Path) -> None:
    """PermissionError unless `path` is this user's own directory or regular file, writable by no one else."""
    info = path.lstat()
    kind_ok = stat.S_ISDIR(info.st_mode) or stat.S_ISREG(info.st_mode)
    if not kind_ok:
        raise PermissionError(f"{path}: not a plain directory or file; refusing to load compiled policies from it")
    if info.st_uid != os.getuid():
        raise PermissionError(f"{path}: owned by uid {info.st_uid}, not this user ({os.getuid()}); refusing to load it")
    if info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise PermissionError(
            f"{path}: writable by others (mode {stat.S_IMODE(info.st_mode):04o}); refusing to load compiled "
            f"policies from it (remove it, or set {CACHE_DIR_ENV} to a private directory)"
        )


class CActor:
    """A generated C policy compiled with host gcc (-O2 -ffp-contract=off) and called through ctypes.

    The library is cached under `$RIP_TORCHRL_CACHE` (default: `rip_torchrl_cactor_<uid>` in the system
    temp dir) by the sha256 of the source, the header and the flags, so a changed file is always rebuilt.
    Loading a library runs its constructors, so one is loaded only from a directory and a file this user owns
    and no one else can write (PermissionError otherwise): nothing planted in a shared temp dir runs. It is
    called in a child process first (`probe_in_child`): a policy that crashes is a CPolicyError, not a crash.
    """

    def __init__(self, c_source_path: str | Path, cache_dir: str | Path | None = None) -> None:
        self.path = _existing_file(c_source_path, "C source file")
        header = _existing_file(self.path.parent / HEADER_NAME, f"header (needed by {self.path.name})")
        digest = hashlib.sha256()
        for part in (self.path.read_bytes(), header.read_bytes(), " ".join(HOST_FLAGS).encode()):
            digest.update(hashlib.sha256(part).digest())
        default = Path(tempfile.gettempdir()) / f"rip_torchrl_cactor_{os.getuid()}"
        cache = Path(cache_dir or os.environ.get(CACHE_DIR_ENV) or default)
        cache.mkdir(mode=0o700, parents=True, exist_ok=True)
        _check_private(cache)
        self.library_path = cache / f"{self.path.stem}_{digest.hexdigest()[:20]}.so"
        if self.library_path.exists():
            _check_private(self.library_path)
        else:
            # Build under a private name, then rename: concurrent users never load a half-written library.
            partial = cache / f".{self.library_path.name}.{os.getpid()}.tmp"
            # Against the header's prototype: a rip_policy_act of another signature (which ctypes would call
            # with the wrong ABI) fails to build.
            build_shared_library(self.path, partial, prototypes=header)
            os.replace(partial, self.library_path)
        probe_in_child(self.library_path, self.path)
        self._library = ctypes.CDLL(str(self.library_path))
        self._act = self._library.rip_policy_act
        self._act.argtypes = [ctypes.c_void_p]
        self._act.restype = ctypes.c_float

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        batch = observation_batch(observation)
        row_bytes = batch.strides[0]
        base = batch.ctypes.data
        act = self._act
        action = np.fromiter((act(base + row * row_bytes) for row in range(batch.shape[0])), np.float32, len(batch))
        return action.reshape(-1, 1)
