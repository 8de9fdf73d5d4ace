"""The initial-state distribution: the seed's reset, and rip-train's upright curriculum on top of it."""

import math

import pytest
import torch

from rip_torchrl.config import compose_config
from rip_torchrl.envs.factory import make_env
from rip_torchrl.task.reset import ResetDistribution, UprightCurriculum
from rip_torchrl.train import make_training_env


def _sample(reset, count: int = 20_000) -> torch.Tensor:
    return _draw(reset, count)[0]


def _draw(reset, count: int = 20_000) -> tuple[torch.Tensor, torch.Tensor]:
    """(initial states, which the curriculum drew)."""
    return reset.sample(torch.Size([count]), torch.Generator().manual_seed(0), torch.float64)


def _distance_from_upright(pendulum_angle: torch.Tensor) -> torch.Tensor:
    return torch.remainder(pendulum_angle + math.pi, 2 * math.pi).sub(math.pi).abs()


def test_seed_reset_hangs_within_45_degrees_at_rest():
    states = _sample(ResetDistribution())
    assert states[:, 0].abs().max() <= math.pi / 4
    assert (_distance_from_upright(states[:, 1]) >= 3 * math.pi / 4).all()
    assert (states[:, 2:] == 0).all(), "zero velocities and zero current"


def test_curriculum_starts_its_share_of_episodes_near_upright():
    curriculum = UprightCurriculum(ResetDistribution(), fraction=0.3, pendulum_angle=(-0.3, 0.3))
    states, from_curriculum = _draw(curriculum)
    near_upright = _distance_from_upright(states[:, 1]) <= 0.3
    hanging = _distance_from_upright(states[:, 1]) >= 3 * math.pi / 4
    assert (near_upright | hanging).all(), "every start is either the seed's or the curriculum's"
    share = near_upright.double().mean().item()
    print(f"upright share {share:.3f} of 20000 (asked 0.3)")
    assert share == pytest.approx(0.3, abs=0.015)
    assert torch.equal(from_curriculum, near_upright), "the curriculum names the starts it drew"
    assert not _draw(ResetDistribution())[1].any(), "the seed's reset draws none"
    assert states[:, 0].abs().max() <= math.pi / 4, "the arm keeps the seed's range"
    assert (states[:, 2:] == 0).all()


def test_curriculum_starts_are_catches_with_velocities_in_their_ranges():
    curriculum = UprightCurriculum(
        ResetDistribution(), fraction=0.5, arm_velocity=(-1.0, 1.0), pendulum_velocity=(-2.0, 2.0)
    )
    states, upright = _draw(curriculum)
    for column, bound in ((2, 1.0), (3, 2.0)):
        velocity = states[upright, column]
        print(f"state {column}: curriculum velocities in [{velocity.min():.3f}, {velocity.max():.3f}] (bound {bound})")
        assert velocity.abs().max() <= bound and velocity.abs().max() > 0.95 * bound
        assert velocity.mean().abs() < 0.05 * bound, "uniform about zero"
    assert (states[~upright, 2:] == 0).all(), "the seed's starts stay at rest"
    assert (states[:, 4] == 0).all(), "zero current"


def test_a_curriculum_at_rest_draws_what_it_drew_before_the_velocity_ranges():
    """Runs of the at-rest curriculum resume on the same random stream."""
    at_rest = UprightCurriculum(ResetDistribution(), fraction=0.5)
    generator = torch.Generator().manual_seed(0)
    states, _ = at_rest.sample(torch.Size([1000]), generator, torch.float64)
    replay = torch.Generator().manual_seed(0)
    seed_states, _ = ResetDistribution().sample(torch.Size([1000]), replay, torch.float64)
    draws = torch.rand((1000, 2), generator=replay, dtype=torch.float64)
    expected_phi = torch.where(draws[:, 0] < 0.5, -0.3 + 0.6 * draws[:, 1], seed_states[:, 1])
    assert torch.equal(states[:, 1], expected_phi)
    assert torch.equal(generator.get_state(), replay.get_state()), "no extra draws"


def test_no_curriculum_keeps_the_seeds_random_stream():
    """Runs started before the curriculum existed must draw the same initial states."""
    assert torch.equal(_sample(ResetDistribution()), _sample(UprightCurriculum(ResetDistribution(), fraction=0.0)))


@pytest.mark.parametrize(
    ("fraction", "pendulum_angle", "message"),
    [(-0.1, (-0.3, 0.3), "must be in"), (1.5, (-0.3, 0.3), "must be in"), (0.5, (-0.3, 2.5), "overlaps")],
)
def test_bad_curriculum_is_refused(fraction, pendulum_angle, message):
    with pytest.raises(ValueError, match=message):
        UprightCurriculum(ResetDistribution(), fraction=fraction, pendulum_angle=pendulum_angle)


def test_an_inverted_velocity_range_names_its_key():
    with pytest.raises(ValueError, match=r"upright_start_pendulum_velocity = \(2.0, -2.0\)"):
        UprightCurriculum(ResetDistribution(), fraction=0.5, pendulum_velocity=(2.0, -2.0))


def test_training_takes_the_curriculum_and_evaluation_does_not():
    cfg = compose_config(["collector.upright_start_fraction=0.5"])
    training = _distance_from_upright(make_training_env(cfg, num_envs=64, seed=0).reset()["state"][:, 1])
    assert (training <= 0.3).any() and (training >= 3 * math.pi / 4).any()
    evaluation = _distance_from_upright(make_env(cfg, batch_size=(64,), seed=0).reset()["state"][:, 1])
    assert (evaluation >= 3 * math.pi / 4).all(), "make_env (evaluation, rip-eval) starts from the seed's reset"


def test_the_env_marks_every_step_of_a_curriculum_episode_and_none_of_the_seeds():
    """`curriculum_start`, written at reset, is how the stopping rule's window leaves the curriculum out."""
    # 10-step episodes: the pendulum stays near where it started
    cfg = compose_config(["env.episode_time=0.05", "collector.upright_start_fraction=0.5"])
    env = make_training_env(cfg, num_envs=8, seed=0)
    with torch.no_grad():
        rollout = env.rollout(48, break_when_any_done=False)
    marks = rollout["curriculum_start"].squeeze(-1)
    done = rollout["next", "done"].squeeze(-1)
    near_upright = _distance_from_upright(rollout["state"][..., 1]) < math.pi / 2
    assert done.sum() == 8 * 4
    assert torch.equal(marks, near_upright), "marked exactly the steps of the episodes that started near upright"
    assert 0 < int(marks[done].sum()) < int(done.sum()), "both kinds of episode occur"
    assert torch.equal(rollout["next", "curriculum_start"], rollout["curriculum_start"]), "kept through the steps"
    evaluation = make_env(cfg, batch_size=(8,))
    assert not evaluation.reset()["curriculum_start"].any(), "the evaluation env has no curriculum"


def test_a_curriculum_key_of_the_wrong_type_names_the_key():
    with pytest.raises(Exception, match="upright_start_fraction"):
        make_training_env(compose_config(["collector.upright_start_fraction=lots"]), num_envs=2, seed=0)
