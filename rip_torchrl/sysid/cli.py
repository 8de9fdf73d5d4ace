"""`rip-sysid`: fit a plant file to recordings from a rig (or the QEMU firmware in the loop).

    rip-sysid recordings=[excitation.npz]
    rip-sysid recordings=[a.npz,b.npz] plant=qube_servo2 name=my_rig

Writes `<run dir>/identified/` as one set: `plant/<name>.yaml` (the INTERFACES.md plant schema), `report.md`,
`report.json` and `prediction.png`. Every tool takes the plant as `plant=<run dir>/identified/plant/<name>.yaml`
(`identified/` is also a Hydra config directory). docs/sim2real.md walks through the loop.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from rip_torchrl.config import CONFIG_DIR, build_dataclass, compose_config, plant_of, to_mapping
from rip_torchrl.errors import RipError, quiet_on_broken_pipe
from rip_torchrl.evaluation.files import atomic_directory, run_hydra_cli
from rip_torchrl.processes import end_with_launcher
from rip_torchrl.sysid import data, report
from rip_torchrl.sysid.fit import FitSettings, estimate_states, fit, pendulum_sign_errors
from rip_torchrl.sysid.model import PlantModel

OUTPUT_DIR = "identified"


@dataclass(frozen=True)
class SysidConfig:
    """The top-level keys of `conf/sysid.yaml` (the plant group is the prior)."""

    recordings: tuple[str, ...]
    name: str | None
    free: tuple[str, ...]
    fix_order: tuple[str, ...]
    window_steps: int
    holdout_fraction: float
    prediction_steps: int
    estimate_steps: int
    prior_std: float
    max_relative_std: float
    max_iterations: int
    jacobian: str
    substeps: int
    motor_model: str
    threads: int

    def __post_init__(self) -> None:
        for key in ("window_steps", "prediction_steps", "estimate_steps", "substeps", "threads"):
            if getattr(self, key) < 1:
                raise ValueError(f"{key} = {getattr(self, key)}: must be >= 1")
        if self.estimate_steps >= self.prediction_steps:
            raise ValueError(f"estimate_steps = {self.estimate_steps}: must be below prediction_steps")

    @classmethod
    def from_config(cls, cfg: DictConfig) -> SysidConfig:
        values = {key: value for key, value in to_mapping(cfg).items() if key != "plant"}
        return build_dataclass(cls, values, "sysid")


# The mirrored pendulum must predict this much better before the recording is refused: a wrong sign costs a
# factor 4-20 at the prior (tests/sysid), a prior 30 % off far less.
MIRRORED_BETTER = 0.5


def compose_sysid_config(overrides: Sequence[str] = ()) -> DictConfig:
    """`conf/sysid.yaml` with Hydra overrides, outside a Hydra app (the Python API of `rip-sysid`)."""
    return compose_config(overrides, config_name="sysid")


def identify(cfg: DictConfig, out: Path) -> Path:
    """Fit, check on held-out data, and write the outputs into `out / identified`; returns the plant file."""
    started = time.perf_counter()
    settings = SysidConfig.from_config(cfg)
    torch.set_num_threads(settings.threads)
    prior = plant_of(cfg)
    parts, first = data.load_segments(settings.recordings)
    data.check_excitation(parts, prior.motor.max_voltage, first.resolution)
    fit_parts, held_parts = data.split(parts, settings.holdout_fraction)
    windows = data.windows(fit_parts, settings.window_steps)
    model = PlantModel(prior, settings.free, first.period_s, settings.substeps, settings.motor_model)
    as_recorded, mirrored = pendulum_sign_errors(model, windows, first.resolution, first.period_s)
    if mirrored < MIRRORED_BETTER * as_recorded:
        raise data.SysidError(
            f"{', '.join(settings.recordings)}: the pendulum encoder counts the other way (the prior predicts "
            f"the pendulum to {mirrored:.3f} rad RMS with its angle mirrored, {as_recorded:.3f} rad as recorded); "
            "swap its A and B wires or rebuild with `rip-flash --pendulum-encoder-sign -1`, then record again"
        )
    fit_settings = FitSettings(**{field.name: getattr(settings, field.name) for field in fields(FitSettings)})
    result = fit(model, windows, first.resolution, first.period_s, fit_settings)
    held = data.windows(held_parts, settings.prediction_steps)
    prediction = None
    if len(held):
        head = data.Windows(held.angles[:, : settings.estimate_steps + 1].contiguous(),
                            held.voltages[:, : settings.estimate_steps].contiguous())  # fmt: skip
        start = estimate_states(model, result.log_scale, head, first.resolution, first.period_s)
        with torch.no_grad():
            predicted = model.predict(result.log_scale, start, held.voltages)
        prediction = report.Prediction(held.angles[:, 1:], predicted)
    name = settings.name or f"{prior.name}_identified"
    plant = model.plant(result.log_scale, name)
    inputs = {
        "recordings": list(settings.recordings), "prior": prior.name, "period_s": first.period_s,
        "counts_per_revolution": first.counts_per_revolution, "fit_steps": sum(part.steps for part in fit_parts),
        "holdout_steps": sum(part.steps for part in held_parts), "windows": len(windows),
        "window_steps": settings.window_steps, "prediction_steps": settings.prediction_steps,
        "estimate_steps": settings.estimate_steps,
    }  # fmt: skip
    summary = report.payload(model, result, prediction, inputs, time.perf_counter() - started)
    header = [f"Identified by rip-sysid from {', '.join(settings.recordings)} (prior: {prior.name}).",
              f"Fitted: {', '.join(result.identified) or 'nothing'}; kept at the prior: "
              f"{', '.join(result.kept_prior) or 'none'}. report.md holds the uncertainties."]  # fmt: skip
    owned = {"plant", "report.json", "report.md", "prediction.png"}
    with atomic_directory(out / OUTPUT_DIR, owned) as staging:
        report.write(staging, plant, header, summary, prediction, first.period_s)
    return out / OUTPUT_DIR / "plant" / f"{name}.yaml"


@hydra.main(config_path=str(CONFIG_DIR), config_name="sysid", version_base="1.3")
def hydra_main(cfg: DictConfig) -> None:
    end_with_launcher()
    try:
        path = identify(cfg, Path(HydraConfig.get().runtime.output_dir))
    except RipError as error:
        raise SystemExit(f"rip-sysid: error: {error}") from None
    identified = path.parent.parent.resolve()
    print((identified / "report.md").read_text())
    print(f"rip-sysid: wrote {path}; use it with: plant={path}")


@quiet_on_broken_pipe
def main() -> None:
    run_hydra_cli("rip-sysid", hydra_main, config_name="sysid")


if __name__ == "__main__":
    main()
