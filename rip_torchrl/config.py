"""Hydra config access: the `conf/` tree and typed views of its groups."""

from __future__ import annotations

import typing
from collections.abc import Mapping, Sequence
from dataclasses import fields
from typing import Any

from hydra import compose, initialize_config_dir
from omegaconf import DictConfig, OmegaConf

from rip_torchrl.errors import RipError
from rip_torchrl.resources import CONFIG_DIR


class ConfigError(RipError, ValueError):
    """A config group holds an unknown key or a value of the wrong kind."""


def compose_config(overrides: Sequence[str] = (), config_name: str = "config") -> DictConfig:
    """`conf/<config_name>.yaml` (rip-train's `config`, or `eval`, `export`, `sysid`) with Hydra overrides,
    composed outside a Hydra app as the CLI composes it."""
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return compose(config_name=config_name, overrides=list(overrides))


def to_mapping(node: Any) -> dict[str, Any]:
    """A plain dict from a DictConfig or a mapping."""
    if isinstance(node, DictConfig):
        return OmegaConf.to_container(node, resolve=True)  # type: ignore[return-value]
    if isinstance(node, Mapping):
        return dict(node)
    raise ConfigError(f"expected a mapping, got {node!r}")


def build_dataclass(cls: type, node: Any, group: str) -> Any:
    """`cls(**node)`, with unknown keys and bad values reported as `group.key`."""
    values = to_mapping(node)
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ConfigError(f"{group}: unknown key(s) {', '.join(unknown)} (known: {', '.join(sorted(known))})")
    hints = typing.get_type_hints(cls)
    for key, value in values.items():
        if isinstance(value, list):
            value = values[key] = tuple(value)
        _check_type(value, hints.get(key), f"{group}.{key}")
    try:
        return cls(**values)
    except (TypeError, ValueError) as error:
        raise ConfigError(f"{group}: {error}") from None


def _check_type(value: Any, hint: Any, dotted_key: str) -> None:
    """Reject a value whose kind does not match a simple annotation (int, float, bool, str)."""
    if hint not in (int, float, bool, str):
        return
    # An int is a valid float (YAML writes 1e-3 as a float but 0 as an int); a bool is never a number.
    accepted = (int, float) if hint is float else (hint,)
    if type(value) not in accepted:
        raise ConfigError(f"{dotted_key} = {value!r}: expected {hint.__name__}, got {type(value).__name__}")
