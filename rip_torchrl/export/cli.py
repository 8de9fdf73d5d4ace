"""`rip-export`: one trained actor -> every deployable form of it, each checked against the PyTorch actor.

    rip-export checkpoint=<run dir | .pt> out=<dir>

Writes to `out`: `actor.onnx` (float), `actor_int8.json` (the int8 model, read by `Int8Actor`),
`actor_int8_qdq.onnx`, `rip_policy.h`, `rip_policy_f32.c`, `rip_policy_q8.c`, `train_config.yaml`
(the run's config, when the checkpoint sits in a run directory) and, last, `manifest.json` with the
parity, footprint and closed-loop numbers. A failed check exits non-zero after everything is written.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import onnx
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from rip_torchrl.config import CONFIG_DIR, ConfigError, build_dataclass, to_mapping
from rip_torchrl.envs.factory import episode_steps, make_env
from rip_torchrl.errors import RipError, quiet_on_broken_pipe
from rip_torchrl.evaluation.files import (
    atomic_directory,
    atomic_path,
    check_can_write,
    run_hydra_cli,
    write_json,
    write_text,
)
from rip_torchrl.evaluation.policies import ArrayPolicy, Policy
from rip_torchrl.export import c_codegen
from rip_torchrl.export.int8.calibration import calibrate
from rip_torchrl.export.int8.qdq import qdq_onnx
from rip_torchrl.export.int8.scheme import HIDDEN_CODES, QuantizedMLP
from rip_torchrl.export.onnx_export import MIN_OPSET, export_float_onnx
from rip_torchrl.export.rollouts import closed_loop_observations, closed_loop_summary, matches_reference
from rip_torchrl.export.runtime import INT8_MODEL_NAME, CActor, Int8Actor, OnnxActor
from rip_torchrl.export.source import ActorSource, load_actor_source
from rip_torchrl.export.toolchain import cortex_m4_footprint
from rip_torchrl.interface.manifest import MANIFEST_NAME, sha256_of
from rip_torchrl.interface.observation import OBSERVATION_KEYS
from rip_torchrl.processes import end_with_launcher
from rip_torchrl.rl.run_directory import adopt_the_trained_plant
from rip_torchrl.rl.tracking import SCALARS_DIR

FLOAT_ONNX_NAME = "actor.onnx"
QDQ_ONNX_NAME = "actor_int8_qdq.onnx"
TRAIN_CONFIG_NAME = "train_config.yaml"
C_FILES = (c_codegen.HEADER_NAME, c_codegen.FLOAT_SOURCE_NAME, c_codegen.INT8_SOURCE_NAME)
# Everything one export writes: replaced as one set; other entries of the output directory are kept.
EXPORT_FILES = (FLOAT_ONNX_NAME, INT8_MODEL_NAME, QDQ_ONNX_NAME, *C_FILES, TRAIN_CONFIG_NAME, MANIFEST_NAME)
MANIFEST_FORMAT = "rip_torchrl.export_manifest/1"


class ExportCheckError(RipError, RuntimeError):
    """An exported variant failed a parity or closed-loop check (the files and manifest are written)."""


@dataclass(frozen=True)
class ExportSettings:
    """`conf/export.yaml` `export:` section."""

    observations: int
    validation_episodes: int
    opset: int
    parity_tolerance: float
    int8_tolerance: float
    swing_up_time_tolerance: float
    arm_optimization: tuple[str, ...]
    input_bits: int
    first_layer_weight_bits: int
    activation_bits: int
    rounding: str
    equalizations: tuple[float, ...]
    success_rate_tolerance: float

    def __post_init__(self) -> None:
        if self.observations < 1:
            raise ValueError(f"observations = {self.observations}: must be >= 1")
        if self.validation_episodes < 0:
            raise ValueError(f"validation_episodes = {self.validation_episodes}: must be >= 0")
        if self.opset < MIN_OPSET:
            raise ValueError(f"opset = {self.opset}: must be >= {MIN_OPSET}")
        for name in ("parity_tolerance", "int8_tolerance", "swing_up_time_tolerance"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} = {getattr(self, name)}: must be > 0")
        if not 0 <= self.success_rate_tolerance < 1:
            raise ValueError(f"success_rate_tolerance = {self.success_rate_tolerance}: must be in [0, 1)")
        if self.activation_bits not in HIDDEN_CODES:
            raise ValueError(f"activation_bits = {self.activation_bits}: expected one of {sorted(HIDDEN_CODES)}")
        if not self.equalizations or not all(isinstance(e, (int, float)) and 0 <= e <= 1 for e in self.equalizations):
            raise ValueError(f"equalizations = {list(self.equalizations)}: expected exponents in [0, 1]")


@dataclass(frozen=True)
class ExportJob:
    """The top-level keys of `conf/export.yaml`."""

    checkpoint: str
    out: str
    seed: int
    threads: int
    export: ExportSettings

    @classmethod
    def from_config(cls, cfg: DictConfig) -> ExportJob:
        for key in ("checkpoint", "out"):
            if cfg.get(key) is None:
                raise ConfigError(f"{key}: required (rip-export checkpoint=<run dir or .pt> out=<dir>)")
        top = {key: cfg[key] for key in ("checkpoint", "out", "seed", "threads")}
        settings = build_dataclass(ExportSettings, cfg.export, "export")
        return cls(**vars(build_dataclass(cls, top | {"export": settings}, "rip-export")))


TASK_GROUPS = ("plant", "reward", "env")


def differences_from_training(cfg: DictConfig, source: ActorSource) -> list[str]:
    """The reward/env groups in which the export config differs from the run's saved config.

    The export config is what the export and its validation use; the plant must be the one the actor was
    trained on, since the exported files carry its constants.
    """
    if source.run_config is None:
        return []
    run_config_path = source.checkpoint_path.parent / ".hydra" / "config.yaml"
    trained_plant = source.run_config.plant.get("name")
    if to_mapping(source.run_config.plant) != to_mapping(cfg.plant):
        raise ConfigError(
            f"plant: the checkpoint was trained on plant {trained_plant!r} ({run_config_path}) but the export "
            f"config has plant {cfg.plant.get('name')!r} (or that plant file changed since training); "
            f"pass plant={trained_plant}"
        )
    return [
        group
        for group in TASK_GROUPS[1:]
        if group in source.run_config and to_mapping(source.run_config[group]) != to_mapping(cfg[group])
    ]


def config_hash(cfg: DictConfig) -> str:
    """sha256 of the plant, reward and env config the actor is exported and validated with (canonical JSON)."""
    relevant = {group: to_mapping(cfg[group]) for group in TASK_GROUPS}
    return hashlib.sha256(json.dumps(relevant, sort_keys=True).encode()).hexdigest()


def display_path(path: Path) -> str:
    """`path` relative to the working directory when it lies below it (no machine-specific prefix)."""
    resolved = path.resolve()
    try:
        return str(resolved.relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(resolved)


def write_bytes(path: Path, data: bytes) -> None:
    with atomic_path(path) as temporary:
        temporary.write_bytes(data)


def error_stats(values: np.ndarray, reference: np.ndarray) -> dict[str, float]:
    difference = np.abs(values.astype(np.float64) - reference.astype(np.float64))
    return {"max_abs": float(difference.max()), "p99_abs": float(np.percentile(difference, 99))}


def training_summary(run_dir: Path) -> dict[str, dict[str, float]]:
    """Last and best value of each scalar rip-train logged (`logs/scalars/<group>/<name>.csv`, rows step,value)."""
    summary: dict[str, dict[str, float]] = {}
    for path in sorted((run_dir / SCALARS_DIR).glob("*/*.csv")):
        rows = []
        with path.open() as handle:
            for row in csv.reader(handle):
                try:
                    rows.append((float(row[0]), float(row[1])))
                except (IndexError, ValueError):
                    continue
        if rows:
            values = [value for _, value in rows if math.isfinite(value)]
            summary[f"{path.parent.name}/{path.stem}"] = {
                "last_step": rows[-1][0],
                "last": rows[-1][1],
                "max": max(values) if values else math.nan,
            }
    return summary


class _Checks:
    """The pass/fail list of the manifest."""

    def __init__(self) -> None:
        self.rows: list[dict[str, Any]] = []

    def at_most(self, name: str, value: float, limit: float) -> None:
        self.rows.append({"name": name, "value": value, "limit": limit, "passed": bool(value <= limit)})

    def holds(self, name: str, passed: bool, detail: str) -> None:
        self.rows.append({"name": name, "value": detail, "limit": None, "passed": bool(passed)})

    @property
    def failed(self) -> list[str]:
        return [f"{row['name']} = {row['value']} (limit {row['limit']})" for row in self.rows if not row["passed"]]


def validate_closed_loop(
    cfg: DictConfig,
    settings: ExportSettings,
    seed: int,
    variants: dict[str, Policy],
    checks: _Checks,
    progress: Callable[[str], None],
) -> dict[str, Any]:
    """Each variant over `settings.validation_episodes` seeded resets; every exported one must match "pytorch"."""
    closed_loop: dict[str, Any] = {"episodes": settings.validation_episodes, "seed": seed}
    if not settings.validation_episodes:
        return closed_loop
    env = make_env(cfg, batch_size=(settings.validation_episodes,), seed=seed)
    for name, policy in variants.items():
        closed_loop[name] = closed_loop_summary(env, policy, seed)
        progress(f"closed loop {name}: {json.dumps(closed_loop[name])}")
    reference = closed_loop["pytorch"]
    # The QDQ graph rounds differently by design (docs/export.md); it is reported, not required to match.
    for name in ("onnx", "int8_reference", "c_f32", "c_q8"):
        result = closed_loop[name]
        result["matches_pytorch"] = matches_reference(
            result, reference, settings.success_rate_tolerance, settings.swing_up_time_tolerance
        )
        checks.holds(
            f"closed_loop.{name}_matches_pytorch",
            result["matches_pytorch"],
            f"success {result['success_rate']} vs {reference['success_rate']}, median swing-up "
            f"{result['swing_up_time_median_s']} vs {reference['swing_up_time_median_s']} s",
        )
    return closed_loop


def run_export(cfg: DictConfig) -> dict[str, Any]:
    """The whole export; returns the manifest. Raises ExportCheckError after writing if a check failed."""
    job = ExportJob.from_config(cfg)
    check_can_write(Path(job.out), "out")
    settings = job.export
    torch.set_num_threads(job.threads)
    started = time.perf_counter()

    def progress(message: str) -> None:
        print(f"[rip-export {time.perf_counter() - started:6.1f} s] {message}", flush=True)

    # One env for the calibration rollouts, the actor's action spec and the metadata (the closed-loop
    # validation, over another number of resets, builds its own).
    calibration_envs = math.ceil(settings.observations / episode_steps(cfg))
    env = make_env(cfg, batch_size=(calibration_envs,), seed=job.seed)
    source = load_actor_source(job.checkpoint, env)
    differences = differences_from_training(cfg, source)
    progress(f"actor {display_path(source.checkpoint_path)}: layers {source.layer_sizes}")
    if differences:
        progress(f"note: the export config's {' and '.join(differences)} differ from the training run's")

    plant, period = env.base_env.plant, env.base_env.period
    observations = closed_loop_observations(env, source.policy, settings.observations, job.seed)
    with torch.no_grad():
        torch_action = source.network(torch.from_numpy(observations)).numpy()
    progress(f"{len(observations)} closed-loop observations from {calibration_envs} episodes")

    constants = c_codegen.PolicyConstants(
        plant_name=plant.name,
        period_s=period,
        voltage_scale=plant.motor.max_voltage,
        checkpoint_sha256=source.checkpoint_sha256,
    )
    metadata = {
        "plant": plant.name,
        "period_s": repr(period),
        "observation_order": ",".join(OBSERVATION_KEYS),
        "voltage_scale": repr(plant.motor.max_voltage),
        "action": "normalized motor voltage in [-1, 1]; volts = action * voltage_scale",
        "source_checkpoint": display_path(source.checkpoint_path),
        "checkpoint_sha256": source.checkpoint_sha256,
        "config_hash": config_hash(cfg),
    }
    out = Path(job.out)
    with atomic_directory(out, EXPORT_FILES) as stage:
        manifest, failed = _write_export_set(
            stage,
            cfg,
            job,
            source,
            observations,
            calibration_envs,
            torch_action,
            constants,
            metadata,
            differences,
            progress,
        )
    progress(f"wrote {display_path(out)} ({', '.join(manifest['files'])}, {MANIFEST_NAME})")
    if failed:
        raise ExportCheckError("failed checks: " + "; ".join(failed) + f" (details in {out / MANIFEST_NAME})")
    return manifest


def _write_export_set(
    out: Path,
    cfg: DictConfig,
    job: ExportJob,
    source: ActorSource,
    observations: np.ndarray,
    calibration_envs: int,
    torch_action: np.ndarray,
    constants: c_codegen.PolicyConstants,
    metadata: dict[str, str],
    differences: list[str],
    progress: Callable[[str], None],
) -> tuple[dict[str, Any], list[str]]:
    """Every file of the export into `out` (a staging directory), each checked; (manifest, failed checks)."""
    settings = job.export
    checks = _Checks()
    parity: dict[str, Any] = {}
    onnx_actor = _write_float_onnx(out, source, metadata, observations, torch_action, settings, checks, parity)
    quantized, quantization, int8_actor, qdq_actor = _write_int8(out, source, metadata, observations, torch_action,
                                                                 settings, checks, parity)  # fmt: skip
    progress(f"actor.onnx and int8 model written; parity {json.dumps(parity)}")
    c_float_actor, c_int8_actor, footprint = _write_c(out, source, quantized, constants, observations, torch_action,
                                                      int8_actor(observations), settings, checks, parity)  # fmt: skip
    progress(f"C sources written; Cortex-M4 footprint {json.dumps(footprint)}")
    variants = {
        "pytorch": source.policy,
        "onnx": ArrayPolicy(onnx_actor, FLOAT_ONNX_NAME),
        "int8_reference": ArrayPolicy(int8_actor, INT8_MODEL_NAME),
        "c_f32": ArrayPolicy(c_float_actor, c_codegen.FLOAT_SOURCE_NAME),
        "c_q8": ArrayPolicy(c_int8_actor, c_codegen.INT8_SOURCE_NAME),
        "onnx_qdq": ArrayPolicy(qdq_actor, QDQ_ONNX_NAME),
    }
    closed_loop = validate_closed_loop(cfg, settings, job.seed + 1, variants, checks, progress)

    training: dict[str, Any] = {}
    if source.run_config is not None:
        run_dir = source.checkpoint_path.parent
        write_text(out / TRAIN_CONFIG_NAME, OmegaConf.to_yaml(source.run_config))
        training = {"run_dir": display_path(run_dir), "scalars": training_summary(run_dir),
                    "init_from": source.run_config.get("init_from")}  # fmt: skip
    files = [FLOAT_ONNX_NAME, INT8_MODEL_NAME, QDQ_ONNX_NAME, *C_FILES]
    files += [TRAIN_CONFIG_NAME] if training else []
    manifest = {
        "format": MANIFEST_FORMAT,
        "source": {
            **metadata,
            "groups_differing_from_training": differences,
            "layer_sizes": list(source.layer_sizes),
        },
        "files": {name: {"bytes": (out / name).stat().st_size, "sha256": sha256_of(out / name)} for name in files},
        "calibration": {"observations": len(observations), "episodes": calibration_envs, "seed": job.seed},
        "quantization": quantization,
        "parity": parity,
        "footprint_cortex_m4": footprint,
        "closed_loop": closed_loop,
        "training": training,
        "checks": checks.rows,
    }
    write_json(out / MANIFEST_NAME, manifest)
    return manifest, checks.failed


def _write_float_onnx(out: Path, source: ActorSource, metadata: dict[str, str], observations: np.ndarray,
                      torch_action: np.ndarray, settings: ExportSettings, checks: _Checks,
                      parity: dict[str, Any]) -> OnnxActor:  # fmt: skip
    """actor.onnx, checked by ONNX's checker and against PyTorch on the calibration observations."""
    write_bytes(out / FLOAT_ONNX_NAME, export_float_onnx(source.network, settings.opset, metadata).SerializeToString())
    onnx.checker.check_model(str(out / FLOAT_ONNX_NAME), full_check=True)
    onnx_actor = OnnxActor(out / FLOAT_ONNX_NAME)
    parity["onnx_vs_pytorch"] = error_stats(onnx_actor(observations), torch_action)
    checks.at_most("onnx_vs_pytorch.max_abs", parity["onnx_vs_pytorch"]["max_abs"], settings.parity_tolerance)
    return onnx_actor


def _write_int8(out: Path, source: ActorSource, metadata: dict[str, str], observations: np.ndarray,
                torch_action: np.ndarray, settings: ExportSettings, checks: _Checks,
                parity: dict[str, Any]) -> tuple[QuantizedMLP, dict[str, Any], Int8Actor, OnnxActor]:  # fmt: skip
    """The int8 reference model (calibrated on the observations) and its QDQ ONNX twin, each against PyTorch."""
    quantized, quantization = calibrate(
        source.layers,
        observations,
        tuple(float(e) for e in settings.equalizations),
        input_bits=settings.input_bits,
        first_layer_weight_bits=settings.first_layer_weight_bits,
        activation_bits=settings.activation_bits,
        rounding=settings.rounding,
    )
    quantization = {
        "input_bits": settings.input_bits,
        "first_layer_weight_bits": settings.first_layer_weight_bits,
        "activation_bits": settings.activation_bits,
        "rounding": settings.rounding,
        **quantization,
    }
    quantized.save(out / INT8_MODEL_NAME)
    int8_actor = Int8Actor(out / INT8_MODEL_NAME)
    int8_action = int8_actor(observations)
    parity["int8_reference_vs_pytorch"] = error_stats(int8_action, torch_action)
    checks.at_most(
        "int8_reference_vs_pytorch.p99_abs", parity["int8_reference_vs_pytorch"]["p99_abs"], settings.int8_tolerance
    )
    write_bytes(out / QDQ_ONNX_NAME, qdq_onnx(quantized, settings.opset, metadata).SerializeToString())
    qdq_actor = OnnxActor(out / QDQ_ONNX_NAME)
    qdq_action = qdq_actor(observations)
    parity["qdq_onnx_vs_pytorch"] = error_stats(qdq_action, torch_action)
    parity["qdq_onnx_vs_int8_reference"] = error_stats(qdq_action, int8_action)
    return quantized, quantization, int8_actor, qdq_actor


def _write_c(out: Path, source: ActorSource, quantized: QuantizedMLP, constants: c_codegen.PolicyConstants,
             observations: np.ndarray, torch_action: np.ndarray, int8_action: np.ndarray, settings: ExportSettings,
             checks: _Checks, parity: dict[str, Any]) -> tuple[CActor, CActor, dict[str, Any]]:  # fmt: skip
    """rip_policy.h and the float and int8 C sources, compiled on the host against PyTorch and the int8
    reference (bit for bit), and cross-compiled for their Cortex-M4 footprint."""
    write_text(out / c_codegen.HEADER_NAME, c_codegen.render_header(source.layer_sizes, constants))
    write_text(out / c_codegen.FLOAT_SOURCE_NAME, c_codegen.render_float_source(source.layers, constants))
    write_text(out / c_codegen.INT8_SOURCE_NAME, c_codegen.render_int8_source(quantized, constants))
    c_float_actor = CActor(out / c_codegen.FLOAT_SOURCE_NAME)
    c_int8_actor = CActor(out / c_codegen.INT8_SOURCE_NAME)
    parity["c_f32_vs_pytorch"] = error_stats(c_float_actor(observations), torch_action)
    checks.at_most("c_f32_vs_pytorch.max_abs", parity["c_f32_vs_pytorch"]["max_abs"], settings.parity_tolerance)
    c_int8_action = c_int8_actor(observations)
    mismatches = int(np.count_nonzero(c_int8_action.view(np.uint32) != int8_action.view(np.uint32)))
    parity["c_q8_vs_int8_reference_mismatches"] = mismatches
    checks.holds("c_q8_bit_exact_with_int8_reference", mismatches == 0, f"{mismatches} of {len(observations)} differ")
    footprint = {
        name: cortex_m4_footprint(out / name, settings.arm_optimization).as_dict()
        for name in (c_codegen.FLOAT_SOURCE_NAME, c_codegen.INT8_SOURCE_NAME)
    }
    return c_float_actor, c_int8_actor, footprint


def check_out_per_job(overrides: Sequence[str], multirun: bool) -> None:
    """ConfigError when the jobs of a multirun (`rip-export -m`) would all write one `out`: it must name
    each job's own directory through an interpolation, e.g. `out=exports/${hydra:job.num}`."""
    if not multirun:
        return
    given = [override.split("=", 1)[1] for override in overrides if override.lstrip("+").startswith("out=")]
    if given and "${" not in given[-1]:
        raise ConfigError(f"out = {given[-1]}: every job of this multirun (-m) would overwrite it; give each its "
                          f"own directory, e.g. out={given[-1].rstrip('/')}/${{hydra:job.num}}")  # fmt: skip


@hydra.main(config_path=str(CONFIG_DIR), config_name="export", version_base="1.3")
def hydra_main(cfg: DictConfig) -> None:
    end_with_launcher()
    try:
        hydra_config = HydraConfig.get()
        check_out_per_job(hydra_config.overrides.task, hydra_config.mode == RunMode.MULTIRUN)
        if cfg.get("checkpoint") is not None:
            note = adopt_the_trained_plant(cfg, Path(cfg.checkpoint), hydra_config.overrides.task)
            if note:
                print(f"rip-export: {note}", flush=True)
        run_export(cfg)
    except (RipError, FileNotFoundError) as error:
        raise SystemExit(f"rip-export: error: {error}") from None


@quiet_on_broken_pipe
def main() -> None:
    run_hydra_cli("rip-export", hydra_main, config_name="export")


if __name__ == "__main__":
    main()
