"""The firmware's constants header (`rip_constants.h`), generated from the plant YAML and env config.

One source of truth: the control period, encoder resolution, voltage range, arm travel and the velocity
filter of `rip_torchrl.plant.sensors.SensorModel` reach the C core only through this file, never by hand.

    python -m rip_torchrl.hil.constants --out firmware/build/qemu/rip_constants.h plant=seed_rip env=sim2real

With `--messages-out`, also the protocol table's `rip_messages.h` (`rip_torchrl.interface.c_messages`).
"""

from __future__ import annotations

import argparse
import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from omegaconf import DictConfig

from rip_torchrl.config import ConfigError, build_dataclass, compose_config, plant_of
from rip_torchrl.evaluation.files import write_text
from rip_torchrl.interface.c_messages import header as messages_header
from rip_torchrl.interface.messages import PROTOCOL_VERSION
from rip_torchrl.plant.sensors import SensorModel

# The firmware quantizes angles like a real encoder: it is built for the sensors of env=sim2real, the env
# rip-train trains on (2048 counts, 50 Hz velocity filter). This config's plant is the nominal one in
# lock-step (the action applies in the period it was computed for, no latency, the encoders at their fixed
# count phase): rip-hil's default, and the pure-simulation comparison. `rip-hil --env sim2real|stress` flies
# the per-episode conditions instead.
DEFAULT_OVERRIDES = (
    "env=sim2real",
    "env.action_delay=0",
    "env.latency=[0.0,0.0]",
    "env.sensors.random_count_phase=false",
    "env.randomization.relative_range=0.0",
    "~env.randomization.per_parameter",
    "~env.randomization.log_uniform_factor",
)


@dataclass(frozen=True)
class FirmwareConstants:
    """What the firmware needs to know about the plant and its sensors.

    period: Ts (s); counts_per_revolution: encoder counts per revolution of both encoders;
    max_voltage: amplifier saturation (V); arm_limit: hardware travel +- (rad);
    velocity_cutoff_hz: the velocity estimator's low-pass cutoff (Hz).
    """

    plant_name: str
    period: float
    counts_per_revolution: int
    max_voltage: float
    arm_limit: float
    velocity_cutoff_hz: float

    def __post_init__(self) -> None:
        if self.counts_per_revolution <= 0 or self.counts_per_revolution > 0xFFFF:
            raise ConfigError(
                f"env.sensors.counts_per_revolution = {self.counts_per_revolution}: the firmware reads encoders, "
                "it needs 1..65535 counts per revolution (e.g. env=sim2real or env.sensors.counts_per_revolution=2048)"
            )
        period_us = self.period * 1e6
        whole = math.isfinite(period_us) and abs(period_us - round(period_us)) < 1e-6
        if not (whole and 0 < round(period_us) <= 0xFFFF):
            raise ConfigError(f"env.period = {self.period} s: the firmware needs a whole number of us up to 65535 us")

    @classmethod
    def from_config(cls, cfg: DictConfig) -> FirmwareConstants:
        """From a composed config (`compose_config([...])`): `cfg.plant` and `cfg.env`."""
        plant = plant_of(cfg)
        sensors = sensor_model(cfg)
        return cls(
            plant_name=plant.name,
            period=float(cfg.env.period),
            counts_per_revolution=sensors.counts_per_revolution,
            max_voltage=plant.motor.max_voltage,
            arm_limit=plant.arm.limit,
            velocity_cutoff_hz=sensors.velocity_cutoff_hz,
        )

    @property
    def period_us(self) -> int:
        return round(self.period * 1e6)

    @property
    def sensors(self) -> SensorModel:
        return SensorModel(counts_per_revolution=self.counts_per_revolution, velocity_cutoff_hz=self.velocity_cutoff_hz)

    def c_values(self) -> dict[str, str]:
        """Macro name -> C literal. Floats are the float32 values torch computes with, so C and Python agree."""
        sensors = self.sensors
        a = sensors.filter_coefficient(self.period)
        # SensorModel multiplies by the Python floats a and (1 - a); torch rounds each to float32.
        return {
            "RIP_PERIOD_S": _float32_literal(self.period),
            "RIP_PERIOD_US": f"{self.period_us}u",
            "RIP_COUNTS_PER_REVOLUTION": f"{self.counts_per_revolution}u",
            "RIP_RESOLUTION_RAD": _float32_literal(sensors.resolution),
            "RIP_MAX_VOLTAGE_V": _float32_literal(self.max_voltage),
            "RIP_ARM_LIMIT_RAD": _float32_literal(self.arm_limit),
            "RIP_VELOCITY_FILTER_A": _float32_literal(a),
            "RIP_VELOCITY_FILTER_B": _float32_literal(1.0 - a),
        }

    @property
    def config_id(self) -> int:
        """CRC-32 of the constants: the firmware reports it in READY, the host checks it against its own."""
        text = "\n".join(f"{name}={value}" for name, value in self.c_values().items())
        return zlib.crc32(f"{self.plant_name}\n{text}".encode())

    def header(self) -> str:
        lines = [
            "/* Generated by python -m rip_torchrl.hil.constants from the plant YAML and env config: do not edit. */",
            "#ifndef RIP_CONSTANTS_H",
            "#define RIP_CONSTANTS_H",
            "",
            f'#define RIP_PLANT_NAME "{self.plant_name}"',
            f"#define RIP_VELOCITY_CUTOFF_HZ {_float32_literal(self.velocity_cutoff_hz)}",
            *(f"#define {name} {value}" for name, value in self.c_values().items()),
            f"#define RIP_CONFIG_ID 0x{self.config_id:08x}u",
            "",
            "#endif",
            "",
        ]
        return "\n".join(lines)


def sensor_model(cfg: DictConfig) -> SensorModel:
    """The env config's sensor model (`cfg.env.sensors`)."""
    return build_dataclass(SensorModel, cfg.env.get("sensors", {}), "env.sensors")


def _float32_literal(value: float) -> str:
    """The shortest decimal that reads back as the same float32, as a C float literal."""
    return np.format_float_scientific(np.float32(value), unique=True) + "f"


def firmware_config(overrides: Sequence[str] = ()) -> DictConfig:
    """The config the firmware is built for: `DEFAULT_OVERRIDES` then the user's overrides."""
    return compose_config([*DEFAULT_OVERRIDES, *overrides])


def write_header(constants: FirmwareConstants, path: Path) -> None:
    write_text(Path(path), constants.header())


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="path of the header to write")
    parser.add_argument("--messages-out", type=Path, help="also write the protocol table's rip_messages.h here")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. plant=qube_servo2")
    args = parser.parse_args(argv)
    constants = FirmwareConstants.from_config(firmware_config(args.overrides))
    write_header(constants, args.out)
    print(f"{args.out}: plant {constants.plant_name}, config id 0x{constants.config_id:08x}")
    if args.messages_out is not None:
        write_text(args.messages_out, messages_header())
        print(f"{args.messages_out}: protocol version {PROTOCOL_VERSION}")


if __name__ == "__main__":
    main()
