"""The training settings: today's values live in conf/ alone, and a run config saved before today's options
still means what that run did (migrate_run_config)."""

import dataclasses
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from rip_torchrl.config import ConfigError, compose_config
from rip_torchrl.envs.factory import make_env
from rip_torchrl.evaluation.policies import load_checkpoint_actor
from rip_torchrl.rl.run_directory import saved_run_config
from rip_torchrl.rl.settings import VALUES_BEFORE_THE_OPTION, Settings, migrate_run_config

# Saved by a run before the critics' LayerNorm, the averaged actor, the curriculum, the smoothness penalties,
# the privileged critics, n-step targets and the success stop existed (export/candidates/README.md).
OLD_RUN_DIR = Path(__file__).parents[2] / "export" / "candidates" / "td3_seed1_350k"
OLD_RUN_CONFIG = OLD_RUN_DIR / ".hydra" / "config.yaml"


def test_a_config_saved_before_todays_options_is_migrated_to_what_that_run_did():
    saved = OmegaConf.load(OLD_RUN_CONFIG)
    assert "critic_layer_norm" not in saved.algo and "stop_success_rate" not in saved.train  # it is that old
    settings = Settings.from_config(migrate_run_config(saved))
    assert settings.algo.critic_layer_norm is False and settings.algo.critic_privileged is False
    assert settings.algo.actor_average_tau == 1.0  # the trained actor itself was evaluated and saved
    assert settings.algo.smoothness_spatial_weight == 0.0 and settings.algo.smoothness_temporal_weight == 0.0
    assert settings.collector.upright_start_fraction == 0.0 and settings.replay_buffer.n_steps == 1
    assert settings.train.actor_hold_frames == 0
    assert settings.train.stop_success_rate > 1.0  # it stopped on the window return or the frame cap only
    # what the saved config does hold is kept
    assert (settings.train.stop_return, settings.collector.num_envs, settings.train.max_frames) == (860.0, 8, 300000)


def test_a_saved_run_config_is_read_migrated():
    run_config, _ = saved_run_config(OLD_RUN_DIR)
    assert run_config.algo.critic_layer_norm is False and run_config.collector.compile_dynamics is False


def test_an_unmigrated_old_config_is_refused_with_the_missing_key_named():
    with pytest.raises(ConfigError, match=r"^algo: .*critic_layer_norm"):
        Settings.from_config(OmegaConf.load(OLD_RUN_CONFIG))


def test_todays_config_holds_every_option_so_no_dataclass_default_contradicts_it():
    today = compose_config()
    for dotted in VALUES_BEFORE_THE_OPTION:
        assert OmegaConf.select(today, dotted) is not None, dotted
    settings = Settings.from_config(today)
    for group in dataclasses.fields(settings):
        for field in dataclasses.fields(getattr(settings, group.name)):
            assert field.default is dataclasses.MISSING or f"{group.name}.{field.name}" not in VALUES_BEFORE_THE_OPTION


def test_migration_keeps_what_the_config_holds_and_today_needs_none():
    today = compose_config()
    assert OmegaConf.to_container(migrate_run_config(today)) == OmegaConf.to_container(today)


def test_that_old_runs_actor_loads_for_rip_eval_and_rip_export():
    env = make_env(compose_config())
    policy = load_checkpoint_actor(OLD_RUN_DIR / "best.pt", env)
    action = policy(env.reset())  # the normalized voltage, as rip-eval and rip-export call it
    assert action.shape == (1,) and torch.isfinite(action).all()
