"""Hydra config access: the `conf/` tree and typed views of its groups."""

from __future__ import annotations

import argparse
import atexit
import contextlib
import difflib
import functools
import shutil
import sys
import tempfile
import typing
from collections.abc import Collection, Mapping, Sequence
from dataclasses import MISSING, fields
from pathlib import Path
from typing import Any

import yaml
from hydra import compose, initialize_config_dir
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from rip_torchrl.errors import RipError
from rip_torchrl.plant.params import PlantParams, plant_from_mapping
from rip_torchrl.resources import CONFIG_DIR, PLANT_CONFIG_DIR


class ConfigError(RipError, ValueError):
    """A config group holds an unknown key or a value of the wrong kind."""


def compose_config(overrides: Sequence[str] = (), config_name: str = "config") -> DictConfig:
    """`conf/<config_name>.yaml` (rip-train's `config`, or `eval`, `export`, `sysid`) with Hydra overrides,
    composed outside a Hydra app as the CLI composes it (`plant=<file>.yaml` included)."""
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return compose(config_name=config_name, overrides=plant_file_overrides(overrides))


# plant=<a .yaml file>: Hydra selects group options by name from its search path, so the file is linked
# as <a temporary config dir>/plant/<stem>.yaml, that dir goes on `hydra.searchpath` and the override
# becomes plant=<stem>. Outside a Hydra app (compose_config) _PLANT_FILES maps the stem and the file's
# `name:` to the user's file, for error messages.
_PLANT_FILES: dict[str, Path] = {}


@functools.cache
def _plant_link_dir() -> Path:
    """This process's temporary config dir for plant files given by path, removed at exit."""
    folder = Path(tempfile.mkdtemp(prefix="rip_plant_"))
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return folder


def plant_file_overrides(overrides: Sequence[str]) -> list[str]:
    """`overrides` with a `plant=<path>.yaml` (or .yml) turned into `plant=<stem>` and a search path entry;
    a missing file, or a stem that a shipped plant already has, is a ConfigError naming it."""
    overrides = list(overrides)
    index = next((i for i, item in enumerate(overrides) if item.startswith("plant=")), None)
    value = overrides[index].split("=", 1)[1] if index is not None else ""
    if not value.endswith((".yaml", ".yml")):
        return overrides
    path = Path(value).expanduser().resolve()
    if not path.is_file():
        raise ConfigError(f"plant={value}: no such file")
    shipped = PLANT_CONFIG_DIR / f"{path.stem}.yaml"
    if shipped.is_file() and shipped.resolve() != path:
        raise ConfigError(f"plant={value}: a shipped plant has the same name ({shipped.name}); rename the file")
    link = _plant_link_dir() / "plant" / f"{path.stem}{path.suffix}"
    link.parent.mkdir(exist_ok=True)
    link.unlink(missing_ok=True)
    link.symlink_to(path)
    _PLANT_FILES[path.stem] = path
    with contextlib.suppress(OSError, yaml.YAMLError):  # a bad file is reported when the plant is built
        named = yaml.safe_load(path.read_text())
        if isinstance(named, dict) and isinstance(named.get("name"), str):
            _PLANT_FILES.setdefault(named["name"], path)
    overrides[index] = f"plant={path.stem}"
    entry = f"file://{_plant_link_dir()}"
    searchpath = next((i for i, item in enumerate(overrides) if item.startswith("hydra.searchpath=")), None)
    if searchpath is None:
        return [*overrides, f"hydra.searchpath=[{entry}]"]
    listed = overrides[searchpath].split("=", 1)[1].strip()
    if not (listed.startswith("[") and listed.endswith("]")):
        raise ConfigError(f"{overrides[searchpath]}: expected a list, e.g. hydra.searchpath=[file:///my/conf]")
    overrides[searchpath] = f"hydra.searchpath=[{listed[1:-1]},{entry}]" if listed[1:-1].strip() else (
        f"hydra.searchpath=[{entry}]")  # fmt: skip
    return overrides


TOOL_CONFIGS = {"rip-train": "config", "rip-eval": "eval", "rip-export": "export", "rip-sysid": "sysid"}


def dashed_options_as_overrides(argv: Sequence[str], tool: str) -> list[str]:
    """`--seed 3` / `--episodes=5` as `seed=3` / `episodes=5` for a Hydra tool, so that the options the
    argparse tools (rip-hil, rip-flash, rip-monitor) spell with dashes work in both forms. Only the
    top-level scalar keys of the tool's config (`conf/<name>.yaml`) convert; Hydra's own flags pass."""
    top_level = yaml.safe_load((CONFIG_DIR / f"{TOOL_CONFIGS[tool]}.yaml").read_text())
    keys = {key for key, value in top_level.items() if not isinstance(value, dict) and key != "defaults"}
    converted: list[str] = []
    arguments = iter(argv)
    for argument in arguments:
        name, equals, value = argument[2:].partition("=")
        key = name.replace("-", "_")
        if not argument.startswith("--") or key not in keys:
            converted.append(argument)
            continue
        if not equals:
            value = next(arguments, None)
            if value is None:
                raise ConfigError(f"{argument}: expected a value, e.g. {argument} 1 (or {key}=1)")
        converted.append(f"{key}={value}")
    return converted


def key_values_as_options(argv: Sequence[str] | None, parser: argparse.ArgumentParser) -> list[str]:
    """`episodes=5` as `--episodes 5` for an argparse tool (`argv` None: the command line), the other
    direction of `dashed_options_as_overrides`. Config group names (`plant=`, `env=`) stay Hydra overrides."""
    argv = sys.argv[1:] if argv is None else argv
    groups = {path.name for path in CONFIG_DIR.iterdir() if path.is_dir()}
    options = {name[2:].replace("-", "_"): name for name in parser._option_string_actions if name.startswith("--")}
    converted: list[str] = []
    for argument in argv:
        key, equals, value = argument.partition("=")
        if not equals or argument.startswith("-") or key not in options or key in groups:
            converted.append(argument)
            continue
        option = options[key]
        if parser._option_string_actions[option].nargs == 0:  # a flag: fault_demo=true
            if value.lower() not in ("true", "false"):
                parser.error(f"{argument}: {option} is a flag, give {key}=true or {key}=false")
            converted += [option] if value.lower() == "true" else []
        else:
            converted += [option, value]
    return converted


def plant_source(cfg: DictConfig) -> str:
    """The file `cfg.plant` was composed from: a `plant=<file>`, a plant on `hydra.searchpath` (rip-sysid's
    output) or `conf/plant/<name>.yaml`."""
    name = str(cfg.plant.get("name", "?"))
    if HydraConfig.initialized():  # the search path holds it, a plant=<file> as a link to the user's file
        runtime = HydraConfig.get().runtime
        name = runtime.choices.get("plant", name)
        for source in runtime.config_sources:
            candidate = Path(source.path) / "plant" / f"{name}.yaml"
            if source.schema == "file" and candidate.is_file():
                return str(candidate.resolve())
    return str(_PLANT_FILES.get(name, PLANT_CONFIG_DIR / f"{name}.yaml"))


def plant_of(cfg: DictConfig) -> PlantParams:
    """`cfg.plant` validated; a bad value is reported against the file it came from (`plant_source`)."""
    return plant_from_mapping(to_mapping(cfg.plant), source=plant_source(cfg))


def to_mapping(node: Any) -> dict[str, Any]:
    """A plain dict from a DictConfig or a mapping."""
    if isinstance(node, DictConfig):
        return OmegaConf.to_container(node, resolve=True)  # type: ignore[return-value]
    if isinstance(node, Mapping):
        return dict(node)
    raise ConfigError(f"expected a mapping, got {node!r}")


def check_known_keys(group: str, given: Collection[str], known: Collection[str]) -> None:
    """ConfigError naming the keys of `group` that are not `known`, each with its close match if it has one."""
    unknown = sorted(set(given) - set(known))
    if not unknown:
        return
    matches = [match for key in unknown for match in difflib.get_close_matches(key, known, n=1, cutoff=0.75)]
    hint = f" (did you mean {', '.join(matches)}?)" if matches else ""
    raise ConfigError(f"{group}: unknown key(s) {', '.join(unknown)}{hint} (known: {', '.join(sorted(known))})")


# Hydra flags after which the command line is not a run's overrides (completion, help, info).
_NOT_A_RUN = {"-sc", "--shell-completion", "-h", "--help", "--hydra-help", "-i", "--info"}
_MISSING = object()


def check_override_keys(argv: Sequence[str], config_name: str) -> None:
    """ConfigError for a `key=value` override whose key `conf/<config_name>.yaml` lacks, with its close match.

    Hydra's own message for it is several lines ("Could not override 'algo.gama'. To append to your config
    use +algo.gama=..."). The config is composed with the command line's group choices (a sweep's first
    one), so `algo=sac algo.alpha_init=0.5` is checked against sac's keys; `+`/`++`/`~` overrides, hydra's
    own keys and anything Hydra cannot parse are left to Hydra.
    """
    if _NOT_A_RUN & set(argv):
        return
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    try:
        overrides = OverridesParser.create().parse_overrides([a for a in argv if "=" in a and not a.startswith("-")])
    except HydraException:
        return
    groups, plain = [], []
    for override in overrides:
        key = override.key_or_group
        if (CONFIG_DIR / key).is_dir() or key.startswith("hydra/") or override.is_add():
            try:  # a sweep over a group: its first choice
                value = next(iter(override.sweep_string_iterator())) if override.is_sweep_override() else None
            except HydraException:
                return
            groups.append(f"{override.get_key_element()}={value}" if value is not None else override.input_line)
        elif not (override.is_delete() or override.is_force_add() or key.startswith("hydra.")):
            plain.append(key)
    if not plain:
        return
    try:
        cfg = compose_config(groups, config_name)
    except (HydraException, RipError, ValueError):
        return  # a bad group choice: Hydra's message names it
    for key in plain:
        if OmegaConf.select(cfg, key, default=_MISSING) is _MISSING:
            parent_key, _, leaf = key.rpartition(".")
            parent = OmegaConf.select(cfg, parent_key, default=None) if parent_key else cfg
            known = list(parent.keys()) if isinstance(parent, DictConfig) else []
            check_known_keys(parent_key or "the config", [leaf], known)


def build_dataclass(cls: type, node: Any, group: str) -> Any:
    """`cls(**node)`, with unknown keys and bad values reported as `group.key`."""
    values = to_mapping(node)
    check_known_keys(group, values, {f.name for f in fields(cls)})
    missing = [
        f.name for f in fields(cls) if f.name not in values and f.default is MISSING and f.default_factory is MISSING
    ]
    if missing:
        raise ConfigError(f"{group}: missing key(s) {', '.join(missing)}")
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
