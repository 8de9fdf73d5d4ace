"""A plant given by its file (`plant=path/to/rig.yaml`) works wherever a shipped plant name does, and a bad
value in it is reported against that file; every tool takes both `--seed 3` and `seed=3`."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from rip_torchrl.config import (
    ConfigError,
    check_override_keys,
    compose_config,
    dashed_options_as_overrides,
    key_values_as_options,
    plant_file_overrides,
    plant_of,
)
from rip_torchrl.envs.factory import make_base_env
from rip_torchrl.hil.cli import make_parser
from rip_torchrl.plant.params import PlantConfigError
from rip_torchrl.resources import PLANT_CONFIG_DIR
from rip_torchrl.rl.settings import Settings


def _rig(folder: Path, file_name: str, name: str, resistance: str = "6.8357") -> Path:
    text = (PLANT_CONFIG_DIR / "seed_rip.yaml").read_text()
    text = text.replace("name: seed_rip", f"name: {name}").replace("resistance: 6.8357", f"resistance: {resistance}")
    path = folder / file_name
    path.write_text(text)
    return path


def test_a_plant_file_by_path_composes_like_a_shipped_plant(tmp_path):
    rig = _rig(tmp_path, "my_rig.yaml", "my_rig", resistance="7.5")
    plant = plant_of(compose_config([f"plant={rig}"]))
    assert plant.name == "my_rig" and plant.motor.resistance == 7.5


def test_a_bad_value_in_a_plant_file_names_that_file(tmp_path):
    rig = _rig(tmp_path, "bad_rig.yaml", "bad_rig", resistance="-1")
    with pytest.raises(PlantConfigError, match=rf"^{rig}: key 'motor.resistance' = -1.0 must be > 0.0$"):
        plant_of(compose_config([f"plant={rig}"]))


def test_a_cli_reports_a_bad_plant_file_in_one_line(tmp_path):
    rig = _rig(tmp_path, "bad_rig.yaml", "bad_rig", resistance="-1")
    tool = Path(sys.executable).parent / "rip-eval"
    command = [str(tool), "policy=baseline", f"plant={rig}", "episodes=1", f"hydra.run.dir={tmp_path / 'eval'}"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert result.returncode == 1
    assert result.stderr.strip() == f"rip-eval: error: {rig}: key 'motor.resistance' = -1.0 must be > 0.0"


def test_a_missing_plant_file_is_named(tmp_path):
    with pytest.raises(ConfigError, match=r"plant=.*nope\.yaml: no such file"):
        plant_file_overrides([f"plant={tmp_path / 'nope.yaml'}"])


def test_a_plant_file_named_like_a_shipped_plant_is_refused(tmp_path):
    """Hydra would pick the shipped conf/plant/seed_rip.yaml over the user's file of the same name."""
    rig = _rig(tmp_path, "seed_rip.yaml", "seed_rip", resistance="7.5")
    with pytest.raises(ConfigError, match="a shipped plant has the same name"):
        plant_file_overrides([f"plant={rig}"])
    assert plant_file_overrides([f"plant={PLANT_CONFIG_DIR / 'seed_rip.yaml'}"])[0] == "plant=seed_rip"


def test_a_search_path_given_on_the_command_line_keeps_its_entries(tmp_path):
    rig = _rig(tmp_path, "my_rig.yaml", "my_rig")
    overrides = plant_file_overrides([f"plant={rig}", "hydra.searchpath=[file:///somewhere]"])
    assert overrides[0] == "plant=my_rig"
    assert overrides[1].startswith("hydra.searchpath=[file:///somewhere,file://")
    assert plant_file_overrides(["plant=qube_servo2", "seed=1"]) == ["plant=qube_servo2", "seed=1"]


def test_hydra_tools_also_take_the_dashed_options_of_the_argparse_tools():
    """One vocabulary: `rip-eval --episodes 5 --seed=3` is `rip-eval episodes=5 seed=3`."""
    argv = ["--episodes", "5", "--seed=3", "--cfg", "job", "-m", "policy=baseline"]
    assert dashed_options_as_overrides(argv, "rip-eval") == ["episodes=5", "seed=3", "--cfg", "job", "-m",
                                                             "policy=baseline"]  # fmt: skip
    assert dashed_options_as_overrides(["--out", "x", "--checkpoint=y"], "rip-export") == ["out=x", "checkpoint=y"]
    with pytest.raises(ConfigError, match=r"^--seed: expected a value, e\.g\. --seed 1 \(or seed=1\)$"):
        dashed_options_as_overrides(["--seed"], "rip-train")


def test_argparse_tools_also_take_key_value_options_but_leave_config_groups_to_hydra():
    parser = make_parser()
    argv = ["episodes=2", "policy_dir=export/reference", "plant=qube_servo2", "env=stress", "fault_demo=true"]
    assert key_values_as_options(argv, parser) == ["--episodes", "2", "--policy-dir", "export/reference",
                                                   "plant=qube_servo2", "env=stress", "--fault-demo"]  # fmt: skip
    assert parser.parse_args(key_values_as_options(["seed=4", "fault_demo=false"], parser)).seed == 4


def test_a_mistyped_key_gets_the_close_match_suggested():
    with pytest.raises(ConfigError, match=r"^algo: unknown key\(s\) gama \(did you mean gamma\?\) \(known: "):
        Settings.from_config(compose_config(["+algo.gama=0.9"]))
    with pytest.raises(ConfigError, match=r"^env: unknown key\(s\) substep \(did you mean substeps\?\) \(known: "):
        make_base_env(compose_config(["+env.substep=8"]))


@pytest.mark.parametrize(("argv", "config_name", "message"), [
    (["algo.gama=0.9"], "config", r"^algo: unknown key\(s\) gama \(did you mean gamma\?\)"),
    (["sed=1"], "config", r"^the config: unknown key\(s\) sed \(did you mean seed\?\)"),
    (["-m", "seed=0,1", "train.max_framez=5"], "config", r"^train: unknown key\(s\) max_framez \(did you mean"),
    ([f"plant={PLANT_CONFIG_DIR / 'qube_servo2.yaml'}", "plant.arm.lenght=0.1"], "config",
     r"^plant\.arm: unknown key\(s\) lenght \(did you mean length\?\) \(known: damping, inertia, length, limit\)"),
    (["episode=3"], "eval", r"^the config: unknown key\(s\) episode \(did you mean episodes\?\)"),
])  # fmt: skip
def test_a_mistyped_override_key_is_named_with_its_close_match_before_hydra_runs(argv, config_name, message):
    """Without `+`, Hydra's own answer to an unknown key is several lines ("Could not override ...")."""
    with pytest.raises(ConfigError, match=message):
        check_override_keys(argv, config_name)


@pytest.mark.parametrize("argv", [
    ["algo=ddpg", "algo.tau=0.01"],  # the chosen group's own keys
    ["+experiment=paper", "train.max_frames=3"],
    ["-m", "hydra/sweeper=optuna", "optim.actor_lr=interval(1e-4,3e-3)", "hydra.sweeper.n_trials=2"],
    ["+algo.new_key=1", "~logger", "hydra.run.dir=x"],  # additions, deletions and hydra's keys are Hydra's
    ["-sc", "install=bash"],
])  # fmt: skip
def test_overrides_of_keys_that_exist_pass_the_check(argv):
    check_override_keys(argv, "config")


def test_the_hydra_tools_complete_their_options_in_bash(tmp_path):
    """README: `eval "$(rip-train -sc install=bash)"`; Hydra answers the shell's query with the config's keys."""
    tool = Path(sys.executable).parent / "rip-train"
    query = subprocess.run([str(tool), "-sc", "query=bash"], capture_output=True, text=True, timeout=120,
                           cwd=tmp_path, env={**os.environ, "COMP_LINE": "rip-train plant=q"})  # fmt: skip
    assert query.stdout.split() == ["plant=qube_servo2"]
