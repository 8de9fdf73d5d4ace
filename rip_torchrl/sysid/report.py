"""What `rip-sysid` writes: the identified plant file, the report (Markdown and JSON) and the held-out plot."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import torch
import yaml
from matplotlib.figure import Figure
from torch import Tensor

from rip_torchrl.evaluation.files import atomic_path, write_json, write_text
from rip_torchrl.plant.dynamics import PHYSICAL_KEYS
from rip_torchrl.plant.params import PlantParams
from rip_torchrl.sysid.fit import FitResult
from rip_torchrl.sysid.model import PlantModel


@dataclass(frozen=True)
class Prediction:
    """Held-out open-loop predictions: measured and predicted angles [N, W, 2] (rad)."""

    measured: Tensor
    predicted: Tensor

    def rms(self) -> tuple[float, float]:
        """RMS error (rad) of (arm, pendulum) over every held-out window and step."""
        error = (self.predicted - self.measured).pow(2).mean(dim=(0, 1)).sqrt()
        return float(error[0]), float(error[1])


def plant_mapping(plant: PlantParams) -> dict:
    """The plant as a mapping in the INTERFACES.md schema (6 significant digits)."""
    mapping = dataclasses.asdict(plant)
    for group in ("arm", "pendulum", "motor"):
        mapping[group] = {key: float(f"{value:.6g}") for key, value in mapping[group].items()}
    mapping["g"] = float(f"{plant.g:.6g}")
    return mapping


def plant_yaml(plant: PlantParams, header: Sequence[str]) -> str:
    comments = "".join(f"# {line}\n" for line in header)
    return comments + yaml.safe_dump(plant_mapping(plant), sort_keys=False)


def parameter_rows(model: PlantModel, result: FitResult) -> list[dict]:
    rows = []
    for column, entry in enumerate(model.free):
        scale = math.exp(float(result.log_scale[column]))
        status = "identified" if entry in result.identified else "kept its prior (not identified by the data)"
        for key in entry.split("+"):
            rows.append({"parameter": key, "fitted_as": entry, "prior": model.prior.value(key),
                         "identified": model.prior.value(key) * scale, "scale": scale,
                         "relative_std": result.relative_std.get(entry), "status": status})  # fmt: skip
    return rows


def payload(model: PlantModel, result: FitResult, prediction: Prediction | None, inputs: dict, seconds: float) -> dict:
    rms = prediction.rms() if prediction is not None else (math.nan, math.nan)
    return {
        "inputs": inputs,
        "parameters": parameter_rows(model, result),
        "kept_prior": list(result.kept_prior),
        "undetermined": [{"weights": d.weights, "relative_std": d.relative_std} for d in result.undetermined],
        "fixed_by_the_user": [key for key in PHYSICAL_KEYS if key not in model.keys],
        "fit_rms_counts": result.rms_counts,
        "iterations": result.iterations,
        "holdout_prediction_rms_rad": {"arm": rms[0], "pendulum": rms[1]},
        "holdout_windows": 0 if prediction is None else len(prediction.measured),
        "seconds": seconds,
    }


def markdown(report: dict, plant_file: str) -> str:
    inputs = report["inputs"]
    lines = [
        f"# rip-sysid: {plant_file}",
        "",
        f"From {', '.join(inputs['recordings'])}: {inputs['fit_steps']} steps fitted in {inputs['windows']} windows "
        f"of {inputs['window_steps']} steps, {inputs['holdout_steps']} held out (period {inputs['period_s']} s, "
        f"{inputs['counts_per_revolution']} counts/rev). Prior: `{inputs['prior']}`. "
        f"{report['iterations']} Levenberg-Marquardt iterations, {report['seconds']:.1f} s.",
        "",
        "| parameter | prior | identified | x prior | relative std | status |",
        "|---|---|---|---|---|---|",
    ]
    for row in report["parameters"]:
        std = "" if row["relative_std"] is None else f"{row['relative_std']:.2%}"
        tied = "" if row["fitted_as"] == row["parameter"] else f" (one scale: `{row['fitted_as']}`)"
        lines.append(f"| `{row['parameter']}` | {row['prior']:.6g} | {row['identified']:.6g} | {row['scale']:.4f} | "
                     f"{std} | {row['status']}{tied} |")  # fmt: skip
    lines += ["", "Not fitted (your measurements and datasheet, kept from the prior): "
              + ", ".join(f"`{key}`" for key in report["fixed_by_the_user"]) + "."]  # fmt: skip
    if report["undetermined"]:
        lines += ["", "With every listed parameter free, the data left these combinations undetermined (moving the "
                  "parameters' logarithms along the weights changes the prediction less than the noise; only what is "
                  "orthogonal to them is identified):", ""]  # fmt: skip
        for direction in report["undetermined"]:
            weights = ", ".join(f"{w:+.2f} `{key}`" for key, w in direction["weights"].items())
            lines.append(f"- {weights} (relative std {direction['relative_std']:.3g})")
    rms = report["holdout_prediction_rms_rad"]
    lines += ["", f"Fit residual: {report['fit_rms_counts']:.3f} counts RMS (the encoder's quantization alone: "
              f"{1 / math.sqrt(12):.3f}).", ""]  # fmt: skip
    if report["holdout_windows"]:
        lines.append(f"Held-out open-loop prediction over {report['holdout_windows']} windows of "
                     f"{inputs['prediction_steps']} steps (initial state from the first "
                     f"{inputs['estimate_steps']}): RMS arm {rms['arm']:.4f} rad, pendulum {rms['pendulum']:.4f} "
                     "rad (`prediction.png`).")  # fmt: skip
    else:
        lines.append("No held-out window: record longer or raise holdout_fraction to check the prediction.")
    return "\n".join(lines) + "\n"


def plot_prediction(prediction: Prediction, period: float, path: Path) -> None:
    figure = Figure(figsize=(10, 5.5))
    axes = figure.subplots(2, 1, sharex=True)
    steps = prediction.measured.shape[1]
    for index, (measured, predicted) in enumerate(zip(prediction.measured, prediction.predicted, strict=True)):
        time = (torch.arange(steps) + index * steps) * period
        for axis, column in zip(axes, (0, 1), strict=True):
            axis.plot(time, measured[:, column], color="black", linewidth=1.0, label="measured" if index == 0 else None)
            axis.plot(time, predicted[:, column], color="tab:red", linewidth=1.0, linestyle="--",
                      label="predicted" if index == 0 else None)  # fmt: skip
            axis.axvline(float(time[0]), color="0.85", linewidth=0.5)
    axes[0].set_ylabel("arm angle theta (rad)")
    axes[1].set_ylabel("pendulum angle phi (rad)")
    axes[1].set_xlabel("held-out time, windows back to back (s)")
    axes[0].legend(loc="upper right")
    axes[0].set_title("open-loop prediction of the identified plant on held-out data")
    figure.tight_layout()
    with atomic_path(path) as temporary:
        figure.savefig(temporary, dpi=110)


def write(out: Path, plant: PlantParams, header: Sequence[str], report: dict, prediction: Prediction | None,
          period: float) -> None:  # fmt: skip
    """Every output into `out` (a staging directory the caller swaps in as one set); the plant file in
    `out/plant/`, so that `out` serves as a Hydra config directory (`hydra.searchpath`)."""
    plant_file = f"plant/{plant.name}.yaml"
    (out / "plant").mkdir()
    write_text(out / plant_file, plant_yaml(plant, header))
    write_json(out / "report.json", report)
    write_text(out / "report.md", markdown(report, plant_file))
    if prediction is not None:
        plot_prediction(prediction, period, out / "prediction.png")
