"""HIL against pure simulation: the same C policy, plant, sensors and resets give the same trajectory
through the firmware under QEMU as in the TorchRL env; with the shipped reference policy (export/reference)
both precisions swing up and balance in HIL exactly when they do in simulation, swing-up time within 10 %."""

from __future__ import annotations

import pytest
import torch

from rip_torchrl.envs.factory import make_env
from rip_torchrl.evaluation.policies import ArrayPolicy
from rip_torchrl.evaluation.rollout import run_episodes
from rip_torchrl.export.runtime import CActor
from rip_torchrl.hil.build import build_image, default_policy_dir
from rip_torchrl.hil.cli import seeded_resets
from rip_torchrl.hil.loop import HilSession, trajectories
from rip_torchrl.hil.qemu import QemuFirmware
from rip_torchrl.resources import REFERENCE_POLICY_DIR

SEED = 0


def hil_and_simulation(hil_config, policy_dir, precision: str, episodes: int, steps: int | None = None):
    """HIL trajectories of the firmware built with `policy_dir`, and the env's rollout of the same C source."""
    torch.set_num_threads(1)
    env = make_env(hil_config, batch_size=(episodes,), seed=SEED)
    policy = ArrayPolicy(CActor(policy_dir / f"rip_policy_{precision}.c"), f"c_{precision}")
    simulated = run_episodes(env, policy, SEED)
    steps = steps or env.base_env.max_steps
    plant_env = make_env(hil_config, seed=SEED).base_env
    elf = build_image("qemu", precision, policy_dir if policy_dir == REFERENCE_POLICY_DIR else None)
    with QemuFirmware(elf) as firmware:
        session = HilSession(firmware.link, firmware.ready, plant_env, seed=SEED)
        initial = seeded_resets(hil_config, episodes, SEED)
        assert torch.equal(initial, simulated.states[:, 0]), "HIL must start from rip-eval's resets"
        runs = [session.run_episode(state, steps=steps) for state in initial]
    faults = [[f"{report.faults:#04x}@{report.step}" for report in run.faults] for run in runs]
    print(f"firmware fault reports per episode: {faults}")
    return trajectories(runs, plant_env.period, steps), simulated


def test_hil_trajectory_is_the_simulated_one(hil_config):
    """100 steps from two resets: the plant states through the firmware track the pure-simulation states
    (the only difference: the policy computed on the Cortex-M4 instead of the host, <= 1e-6 apart)."""
    steps = 100
    hil, simulated = hil_and_simulation(hil_config, default_policy_dir(), "f32", episodes=2, steps=steps)
    for row in range(2):
        length = int(min(hil.valid[row].sum(), simulated.valid[row].sum()))
        error = (hil.states[row, :length, :4] - simulated.states[row, :length, :4].to(torch.float64)).abs().max()
        observation_error = (hil.observations[row, : length - 1] - simulated.observations[row, : length - 1]).abs()
        print(f"episode {row}: {length} states, max |HIL - sim| state {error:.3g}, "
              f"observation {observation_error.max():.3g}")  # fmt: skip
        assert length > 20
        assert error < 1e-3
        assert observation_error.max() < 1e-3


@pytest.mark.skipif(not (REFERENCE_POLICY_DIR / "rip_policy.h").is_file(), reason="export/reference not shipped yet")
@pytest.mark.parametrize("precision", ["f32", "q8"])
def test_reference_policy_swings_up_in_hil_as_in_simulation(hil_config, precision):
    hil, simulated = hil_and_simulation(hil_config, REFERENCE_POLICY_DIR, precision, episodes=2)
    hil_metrics, sim_metrics = hil.metrics(), simulated.metrics()
    print(
        f"{precision}: success HIL {hil_metrics['success'].tolist()} sim {sim_metrics['success'].tolist()}; "
        f"swing-up time HIL {hil_metrics['swing_up_time'].tolist()} sim {sim_metrics['swing_up_time'].tolist()} s"
    )
    assert hil_metrics["success"].all(), "the reference policy must swing up and balance in HIL"
    assert torch.equal(hil_metrics["success"], sim_metrics["success"])
    relative = (hil_metrics["swing_up_time"] - sim_metrics["swing_up_time"]).abs() / sim_metrics["swing_up_time"]
    assert (relative <= 0.10).all(), f"swing-up times differ by {relative.tolist()}"
