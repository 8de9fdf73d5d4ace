"""n-step transitions: the discounted reward sum, the observation n steps ahead, a termination inside the
window stops the bootstrap, windows cross collector batches, and the critics' target discounts by gamma^m."""

import pytest
import torch
from tensordict import TensorDict

from rip_torchrl.config import ConfigError, compose_config
from rip_torchrl.rl.agents import make_actor, make_critic, make_loss
from rip_torchrl.rl.n_step import NStepTransitions
from rip_torchrl.rl.settings import Settings
from rip_torchrl.train import make_training_env

GAMMA = 0.5


def _trajectory(length: int, terminated_at: int | None = None, truncated_at: int | None = None) -> TensorDict:
    """One env's frames `[1, length]`: observation t, next observation t + 100, reward t + 1."""
    done = torch.zeros(1, length, 1, dtype=torch.bool)
    terminated, truncated = done.clone(), done.clone()
    if terminated_at is not None:
        terminated[0, terminated_at] = done[0, terminated_at] = True
    if truncated_at is not None:
        truncated[0, truncated_at] = done[0, truncated_at] = True
    observation = torch.arange(length, dtype=torch.float32).view(1, length, 1)
    return TensorDict(
        {
            "observation": observation,
            "next": {
                "observation": observation + 100,
                "reward": observation + 1,
                "done": done,
                "terminated": terminated,
                "truncated": truncated,
            },
        },
        batch_size=[1, length],
    )


def _expected(trajectory: TensorDict, n_steps: int) -> tuple[list[float], list[float], list[bool], list[int]]:
    """Reward sums, next observations, terminated flags and window lengths, computed step by step."""
    rewards = trajectory["next", "reward"].flatten().tolist()
    done = trajectory["next", "done"].flatten().tolist()
    terminated = trajectory["next", "terminated"].flatten().tolist()
    next_observation = trajectory["next", "observation"].flatten().tolist()
    sums, observations, flags, lengths = [], [], [], []
    for t in range(len(rewards) - n_steps):
        total, k = 0.0, 0
        while True:
            total += GAMMA**k * rewards[t + k]
            if done[t + k] or k == n_steps - 1:
                break
            k += 1
        sums.append(total)
        observations.append(next_observation[t + k])
        flags.append(terminated[t + k])
        lengths.append(k + 1)
    return sums, observations, flags, lengths


@pytest.mark.parametrize("n_steps", [2, 3, 5])
@pytest.mark.parametrize("ends", [{}, {"terminated_at": 6}, {"truncated_at": 4}])
def test_transitions_sum_rewards_and_look_n_steps_ahead(n_steps, ends):
    trajectory = _trajectory(12, **ends)
    transitions = NStepTransitions(n_steps, GAMMA)(trajectory)
    sums, observations, flags, lengths = _expected(trajectory, n_steps)
    assert transitions["observation"].flatten().tolist() == list(range(12 - n_steps))
    assert transitions["next", "reward"].flatten().tolist() == pytest.approx(sums)
    assert transitions["next", "observation"].flatten().tolist() == observations
    # a termination inside the window: no bootstrap from the terminal observation
    assert transitions["next", "terminated"].flatten().tolist() == flags
    assert transitions["steps_to_next_obs"].flatten().tolist() == lengths


def test_windows_cross_collector_batches():
    trajectory = _trajectory(16, terminated_at=9)
    in_one = NStepTransitions(3, GAMMA)(trajectory)
    to_transitions = NStepTransitions(3, GAMMA)
    in_two = torch.cat([to_transitions(trajectory[:, :8]), to_transitions(trajectory[:, 8:])])
    keys = ["observation", ("next", "observation"), ("next", "reward"), ("next", "terminated"), "steps_to_next_obs"]
    for key in keys:
        assert torch.equal(in_one[key], in_two[key]), key


def test_one_step_only_flattens():
    trajectory = _trajectory(8, terminated_at=3)
    transitions = NStepTransitions(1, GAMMA)(trajectory)
    assert transitions.batch_size == torch.Size([8])
    assert torch.equal(transitions["next", "reward"], trajectory["next", "reward"].reshape(8, 1))


def test_critic_target_discounts_by_gamma_to_the_window_length():
    cfg = compose_config(["replay_buffer.n_steps=3"])
    settings = Settings.from_config(cfg)
    env = make_training_env(cfg, num_envs=1, seed=0)
    actor = make_actor(settings.algo, env.action_spec_unbatched)
    loss, _ = make_loss(settings.algo, actor, make_critic(settings.algo), env.action_spec_unbatched)
    next_value = torch.tensor([[2.0], [2.0], [2.0]])
    sample = TensorDict(
        {
            "steps_to_next_obs": torch.tensor([[3], [1], [2]]),
            "next": {
                "reward": torch.ones(3, 1),
                "terminated": torch.tensor([[False], [False], [True]]),
                "done": torch.tensor([[False], [False], [True]]),
                "state_action_value": next_value,
            },
        },
        batch_size=[3],
    )
    target = loss.value_estimator.value_estimate(sample).flatten()
    gamma = settings.algo.gamma
    assert target.tolist() == pytest.approx([1 + gamma**3 * 2, 1 + gamma * 2, 1.0])


def test_n_steps_below_one_is_refused_naming_the_key():
    with pytest.raises(ConfigError, match=r"replay_buffer: n_steps = 0"):
        Settings.from_config(compose_config(["replay_buffer.n_steps=0"]))
