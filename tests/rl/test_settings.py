"""The training settings: a run config saved before today's options still means what that run did."""

from pathlib import Path

import torch
from omegaconf import OmegaConf

from rip_torchrl.config import compose_config
from rip_torchrl.envs.factory import make_env
from rip_torchrl.evaluation.policies import load_checkpoint_actor
from rip_torchrl.rl.settings import Settings

# Saved by a run before the critics' LayerNorm, the averaged actor, the curriculum, the smoothness penalties,
# the privileged critics, n-step targets and the success stop existed (export/candidates/README.md).
OLD_RUN_CONFIG = Path(__file__).parents[2] / "export" / "candidates" / "td3_seed1_350k" / ".hydra" / "config.yaml"


def test_a_config_saved_before_todays_options_builds_the_settings_of_what_that_run_did():
    saved = OmegaConf.load(OLD_RUN_CONFIG)
    assert "critic_layer_norm" not in saved.algo and "stop_success_rate" not in saved.train  # it is that old
    settings = Settings.from_config(saved)
    assert settings.algo.critic_layer_norm is False and settings.algo.critic_privileged is False
    assert settings.algo.actor_average_tau == 1.0  # the trained actor itself was evaluated and saved
    assert settings.algo.smoothness_spatial_weight == 0.0 and settings.algo.smoothness_temporal_weight == 0.0
    assert settings.collector.upright_start_fraction == 0.0 and settings.replay_buffer.n_steps == 1
    assert settings.train.actor_hold_frames == 0
    assert settings.train.stop_success_rate > 1.0  # it stopped on the window return or the frame cap only
    # what the saved config does hold is kept
    assert (settings.train.stop_return, settings.collector.num_envs, settings.train.max_frames) == (860.0, 8, 300000)


def test_that_old_runs_actor_loads_for_rip_eval_and_rip_export():
    env = make_env(compose_config())
    policy = load_checkpoint_actor(OLD_RUN_CONFIG.parents[1] / "best.pt", env)
    action = policy(env.reset())  # the normalized voltage, as rip-eval and rip-export call it
    assert action.shape == (1,) and torch.isfinite(action).all()
