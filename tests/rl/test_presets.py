"""The config presets: the paper's Table II (`+experiment=paper`) and the env conditions a policy is
trained and judged under (`env=default` ideal, `env=sim2real` realistic, `env=stress`)."""

from __future__ import annotations

import pytest
import torch
from hydra import compose, initialize_config_dir

from rip_torchrl.config import CONFIG_DIR, compose_config
from rip_torchrl.envs.factory import make_base_env
from rip_torchrl.evaluation.metrics import ARM_TRAVEL
from rip_torchrl.plant.params import load_plant
from rip_torchrl.rl.settings import Settings


def test_the_paper_preset_is_table_ii_on_the_seed_reward_scale():
    cfg = compose_config(["+experiment=paper"])
    settings = Settings.from_config(cfg)
    assert (settings.optim.actor_lr, settings.optim.critic_lr) == (1e-4, 1e-3)
    assert (settings.replay_buffer.batch_size, settings.replay_buffer.capacity) == (128, 1_000_000)
    assert settings.collector.updates_per_frame == 1.0
    assert settings.train.stop_return == 860.0 and settings.train.stop_success_rate > 1.0
    assert cfg.reward.pendulum_angle == compose_config(["reward=seed_scale"]).reward.pendulum_angle
    algo = settings.algo
    assert algo.actor_average_tau == 1.0 and not algo.critic_layer_norm and not algo.critic_privileged
    assert algo.smoothness_spatial_weight == algo.smoothness_temporal_weight == 0.0
    assert settings.collector.upright_start_fraction == 0.0
    env = make_base_env(cfg)
    assert env.sensors.ideal and not env.randomization.enabled and not env.has_latency and env.action_delay == 0


def test_qube_servo2_trains_on_mirrored_mini_batches_and_seed_rip_on_plain_ones():
    # conf/plant_training/<plant>.yaml: a plant's own training settings, still the command line's to override
    assert Settings.from_config(compose_config(["plant=qube_servo2"])).replay_buffer.mirror_fraction == 0.5
    assert Settings.from_config(compose_config(["plant=seed_rip"])).replay_buffer.mirror_fraction == 0.0
    overridden = compose_config(["plant=qube_servo2", "replay_buffer.mirror_fraction=0.25"])
    assert Settings.from_config(overridden).replay_buffer.mirror_fraction == 0.25
    paper = compose_config(["plant=qube_servo2", "+experiment=paper"])
    assert Settings.from_config(paper).replay_buffer.mirror_fraction == 0.0, "the paper preset samples plainly"


def test_qube_servo2_earns_its_baseline_only_with_the_arm_a_margin_inside_rip_evals_travel():
    # its hardware travel (1.96 rad) is wider than the +-pi/3 a success keeps: without the margin its failures
    # were the arm passing pi/3 after a swing-up, and 2 of 3 seeds missed 99 % (BENCHMARKS.md)
    qube = compose_config(["plant=qube_servo2"]).reward.baseline_arm_angle
    assert qube == 0.95 < ARM_TRAVEL
    assert compose_config(["plant=seed_rip"]).reward.baseline_arm_angle == pytest.approx(ARM_TRAVEL)
    paper = compose_config(["plant=qube_servo2", "+experiment=paper"]).reward
    assert paper.baseline_arm_angle == compose_config(["reward=seed_scale"]).reward.baseline_arm_angle, "the seed's"


def test_rip_train_trains_on_the_realistic_model():
    env = make_base_env(compose_config())
    assert env.sensors.counts_per_revolution == 2048 and env.randomization.enabled and env.has_latency
    assert env.sensors.draws_count_phase, "a rig zeroes its encoders anywhere within a count"
    ranges = env.randomization.per_parameter
    assert "g" not in ranges and "motor.max_voltage" not in ranges  # known on a rig
    assert ranges["arm.damping"] > ranges["motor.resistance"] > ranges["pendulum.mass"]


def test_the_realistic_model_draws_half_its_inductances_log_uniformly_from_2_5_mh_to_0_33_h():
    # Table I's 0.2509 H may be a slip for mH: a policy trained on 0.25 H +-30 % alone held ~55 % at a few mH
    realistic = make_base_env(compose_config(["env=sim2real"]), batch_size=(4000,))
    trusted = make_base_env(compose_config(["env=sim2real", "~env.randomization.log_uniform_factor"]), (4000,))
    for env in (realistic, trusted):
        env.reset()
    nominal = load_plant("seed_rip").motor.inductance
    factor = realistic.coefficients.inductance / nominal
    assert 0.01 - 1e-6 <= factor.min() < 0.011 and factor.max() <= 1.3 + 1e-6
    assert 0.5 < ((factor >= 0.7) & (factor <= 1.3)).float().mean() < 0.6  # half, plus the log half's share
    assert torch.equal(realistic.coefficients.resistance, trusted.coefficients.resistance), "the rest draw the same"
    assert (realistic.sensors, realistic.latency_substeps) == (trusted.sensors, trusted.latency_substeps)


def test_an_identified_plant_knows_its_inductance_to_five_percent():
    env = make_base_env(compose_config(["env=identified"]), batch_size=(2000,))
    env.reset()
    factor = env.coefficients.inductance / load_plant("seed_rip").motor.inductance
    assert factor.min() >= 0.95 - 1e-6 and factor.max() <= 1.05 + 1e-6


@pytest.mark.parametrize(("preset", "delay", "ranges"), [("stress", 1, 0.2), ("default", 0, 0.0)])
def test_stress_and_ideal_presets(preset, delay, ranges):
    env = make_base_env(compose_config([f"env={preset}"]))
    assert env.action_delay == delay and env.randomization.relative_range == ranges
    assert env.sensors.ideal == (preset == "default") and not env.has_latency


@pytest.mark.parametrize(
    ("override", "launcher", "n_jobs"),
    [((), "joblib_launcher.JoblibLauncher", 2), (("hydra/launcher=basic",), "basic_launcher.BasicLauncher", None)],
)
def test_a_sweep_runs_two_jobs_by_default_and_another_launcher_replaces_the_joblib_settings(override, launcher, n_jobs):
    # rip-train -m hydra/launcher=submitit_slurm once failed on "Key 'n_jobs' not in ..." from config.yaml
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(config_name="config", overrides=list(override), return_hydra_config=True)
    assert cfg.hydra.launcher._target_.endswith(launcher)
    assert cfg.hydra.launcher.get("n_jobs") == n_jobs
