"""Plant parameter files (`conf/plant/<name>.yaml`): schema, validation, loading.

The schema is a public contract (see INTERFACES.md): users write their own file
for their hardware and other tools (evaluation, export metadata, firmware
constants) read the same file. All values are SI.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from rip_torchrl.errors import RipError
from rip_torchrl.resources import PLANT_CONFIG_DIR


class PlantConfigError(RipError, ValueError):
    """A plant file is missing a key or holds a value that is not physical."""


@dataclass(frozen=True)
class ArmParams:
    """Rotary arm driven by the motor.

    length: motor axis -> pendulum pivot (m).
    inertia: about the motor axis, rotor excluded, pendulum excluded (kg m^2).
    damping: viscous friction of the arm bearing (N m s/rad).
    limit: hardware travel, the arm must stay inside +-limit (rad).
    """

    length: float
    inertia: float
    damping: float
    limit: float


@dataclass(frozen=True)
class PendulumParams:
    """Free pendulum on the arm tip.

    mass (kg); length: overall length (m); com: pivot -> centre of mass (m);
    inertia: about the centre of mass, perpendicular to the rod (kg m^2);
    damping: viscous friction of the pendulum bearing (N m s/rad).
    """

    mass: float
    length: float
    com: float
    inertia: float
    damping: float


@dataclass(frozen=True)
class MotorParams:
    """Permanent-magnet DC motor and its voltage amplifier.

    resistance (ohm), inductance (H), torque_constant (N m/A),
    back_emf_constant (V s/rad), rotor_inertia (kg m^2), max_voltage: the
    amplifier saturates at +-max_voltage (V).
    """

    resistance: float
    inductance: float
    torque_constant: float
    back_emf_constant: float
    rotor_inertia: float
    max_voltage: float


@dataclass(frozen=True)
class PlantParams:
    """One rotary inverted pendulum, exactly the schema of `conf/plant/*.yaml`."""

    name: str
    g: float
    arm: ArmParams
    pendulum: PendulumParams
    motor: MotorParams

    def __post_init__(self) -> None:
        _check_physical(self, source=f"plant '{self.name}'")

    def replace(self, **dotted: float) -> PlantParams:
        """Copy with some values changed, keys in dotted form: `replace(**{"pendulum.mass": 0.03})`."""
        groups = {
            "arm": dataclasses.asdict(self.arm),
            "pendulum": dataclasses.asdict(self.pendulum),
            "motor": dataclasses.asdict(self.motor),
        }
        top = {"name": self.name, "g": self.g}
        for key, value in dotted.items():
            group, _, field = key.partition(".")
            if field:
                if group not in groups or field not in groups[group]:
                    raise KeyError(f"unknown plant parameter '{key}'")
                groups[group][field] = value
            elif key in top:
                top[key] = value
            else:
                raise KeyError(f"unknown plant parameter '{key}'")
        return PlantParams(
            name=top["name"],
            g=top["g"],
            arm=ArmParams(**groups["arm"]),
            pendulum=PendulumParams(**groups["pendulum"]),
            motor=MotorParams(**groups["motor"]),
        )

    def value(self, dotted_key: str) -> float:
        """The value of one parameter by its dotted key, e.g. `motor.inductance`."""
        group, _, field = dotted_key.partition(".")
        return getattr(getattr(self, group), field) if field else getattr(self, group)

    @property
    def electrical_time_constant(self) -> float:
        """L / R (s): how long the armature current lags the voltage."""
        return self.motor.inductance / self.motor.resistance


_GROUPS: dict[str, type] = {"arm": ArmParams, "pendulum": PendulumParams, "motor": MotorParams}

# (dotted key, lower bound, bound is strict). Zero is allowed where a user may
# want to switch an effect off (a frictionless bearing, a motor without
# inductance, a point-mass pendulum).
_BOUNDS: tuple[tuple[str, float, bool], ...] = (
    ("g", 0.0, True),
    ("arm.length", 0.0, False),
    ("arm.inertia", 0.0, False),
    ("arm.damping", 0.0, False),
    ("arm.limit", 0.0, True),
    ("pendulum.mass", 0.0, False),
    ("pendulum.length", 0.0, True),
    ("pendulum.com", 0.0, False),
    ("pendulum.inertia", 0.0, False),
    ("pendulum.damping", 0.0, False),
    ("motor.resistance", 0.0, True),
    ("motor.inductance", 0.0, False),
    ("motor.torque_constant", 0.0, False),
    ("motor.back_emf_constant", 0.0, False),
    ("motor.rotor_inertia", 0.0, False),
    ("motor.max_voltage", 0.0, True),
)


# Every parameter in SI units is far below this on a bench-top rig; beyond it the float32 simulation overflows.
_UPPER_BOUND = 1e6


def _check_physical(params: PlantParams, source: str) -> None:
    for key, lower, strict in _BOUNDS:
        value = params.value(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise PlantConfigError(f"{source}: key '{key}' = {value!r} is not a number")
        if not math.isfinite(value):
            raise PlantConfigError(f"{source}: key '{key}' = {value!r} is not finite")
        if value > _UPPER_BOUND:
            raise PlantConfigError(f"{source}: key '{key}' = {value!r} must be <= {_UPPER_BOUND:g} (SI units: larger "
                                   "is no bench-top rig, and overflows the float32 simulation)")  # fmt: skip
        if value < lower or (strict and value == lower):
            relation = ">" if strict else ">="
            raise PlantConfigError(f"{source}: key '{key}' = {value!r} must be {relation} {lower}")
    pendulum = params.pendulum
    if pendulum.com > pendulum.length:
        raise PlantConfigError(
            f"{source}: key 'pendulum.com' = {pendulum.com!r} lies beyond 'pendulum.length' = {pendulum.length!r}"
        )
    if pendulum.inertia + pendulum.mass * pendulum.com**2 <= 0.0:
        raise PlantConfigError(
            f"{source}: keys 'pendulum.inertia' and 'pendulum.mass' give a pendulum without inertia about its pivot"
        )
    if params.arm.inertia + params.motor.rotor_inertia <= 0.0:
        raise PlantConfigError(f"{source}: keys 'arm.inertia' and 'motor.rotor_inertia' give an arm without inertia")


def plant_from_mapping(mapping: Mapping[str, Any], source: str = "<mapping>") -> PlantParams:
    """Validate a parsed plant file (dict or OmegaConf node) and build `PlantParams`.

    Extra keys are allowed (notes, citations); the schema's keys are required.
    Errors name the file (`source`) and the dotted key.
    """
    if not isinstance(mapping, Mapping):
        raise PlantConfigError(f"{source}: expected a mapping at the top level, got {type(mapping).__name__}")
    for key in ("name", "g", *_GROUPS):
        if key not in mapping:
            raise PlantConfigError(f"{source}: missing key '{key}'")
    groups: dict[str, Any] = {}
    for group, cls in _GROUPS.items():
        node = mapping[group]
        if not isinstance(node, Mapping):
            raise PlantConfigError(f"{source}: key '{group}' must be a mapping, got {node!r}")
        values = {}
        for field in dataclasses.fields(cls):
            if field.name not in node:
                raise PlantConfigError(f"{source}: missing key '{group}.{field.name}'")
            values[field.name] = _number(node[field.name], f"{group}.{field.name}", source)
        groups[group] = cls(**values)
    name = mapping["name"]
    if not isinstance(name, str) or not name:
        raise PlantConfigError(f"{source}: key 'name' = {name!r} must be a non-empty string")
    g = _number(mapping["g"], "g", source)
    try:
        return PlantParams(name=name, g=g, **groups)
    except PlantConfigError as error:
        raise PlantConfigError(str(error).replace(f"plant '{name}'", source, 1)) from None


def _number(value: Any, key: str, source: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise PlantConfigError(f"{source}: key '{key}' = {value!r} is not a number")
    return float(value)


def load_plant(name_or_path: str | Path) -> PlantParams:
    """Load a plant by name (`seed_rip`, looked up in `conf/plant/`) or by file path."""
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = PLANT_CONFIG_DIR / f"{name_or_path}.yaml"
    if not path.is_file():
        available = sorted(p.stem for p in PLANT_CONFIG_DIR.glob("*.yaml"))
        raise PlantConfigError(f"{path}: no such plant file (shipped plants: {', '.join(available)})")
    try:
        mapping = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise PlantConfigError(f"{path}: not valid YAML: {error}") from None
    return plant_from_mapping(mapping, source=str(path))
