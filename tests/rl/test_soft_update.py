"""`FusedSoftUpdate` is TorchRL's `SoftUpdate` (eq. 14), step for step, and keeps updating after a resume."""

import pytest
import torch
from torchrl.objectives import SoftUpdate

from rip_torchrl.config import build_dataclass, compose_config
from rip_torchrl.rl.agents import AlgoConfig, make_actor, make_critic, make_loss
from rip_torchrl.train import make_training_env


def _loss(algo_name: str):
    cfg = compose_config([f"algo={algo_name}"])
    algo = build_dataclass(AlgoConfig, cfg.algo, "algo")
    spec = make_training_env(cfg, 1, seed=0).action_spec_unbatched
    torch.manual_seed(0)
    return make_loss(algo, make_actor(algo, spec), make_critic(algo), spec)


def _targets(loss) -> dict[str, torch.Tensor]:
    return {key: value.clone() for key, value in loss.state_dict().items() if key.startswith("target_")}


def _perturb_sources(loss, step: int) -> None:
    with torch.no_grad():
        for index, parameter in enumerate(loss.parameters()):
            parameter.add_(0.01 * (step + 1) * (index + 1))


@pytest.mark.parametrize("algo_name", ["td3", "ddpg", "sac"])
def test_fused_soft_update_equals_torchrls_soft_update(algo_name):
    (fused_loss, fused), (reference_loss, _) = _loss(algo_name), _loss(algo_name)
    reference = SoftUpdate(reference_loss, tau=1 - fused.eps)
    for step in range(5):
        _perturb_sources(fused_loss, step)
        _perturb_sources(reference_loss, step)
        before = _targets(fused_loss)
        fused.step()
        reference.step()
        after, expected = _targets(fused_loss), _targets(reference_loss)
        assert after.keys() == expected.keys() and after
        for key in after:
            assert torch.equal(after[key], expected[key]), key
        assert any(not torch.equal(after[key], before[key]) for key in after), "the targets did not move"


def test_after_loading_a_checkpoint_the_fused_update_moves_the_loaded_targets():
    (loss, updater), (saved, _), (reference_loss, _) = _loss("td3"), _loss("td3"), _loss("td3")
    reference = SoftUpdate(reference_loss, tau=1 - updater.eps)  # made before the load: init_ copies targets
    updater.step()  # its tensors are collected before the load
    _perturb_sources(saved, 0)
    loss.load_state_dict(saved.state_dict())
    reference_loss.load_state_dict(saved.state_dict())
    updater.step()
    reference.step()
    after, expected = _targets(loss), _targets(reference_loss)
    for key in after:
        assert torch.equal(after[key], expected[key]), key
    assert any(not torch.equal(after[key], _targets(saved)[key]) for key in after), "the targets did not move"
