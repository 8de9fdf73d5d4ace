"""Networks and losses of the seed paper (Section III.B): `make_actor`, `make_critic`, `make_loss`.

Actor: observation (7) -> 64 ReLU -> 64 ReLU -> 1 -> tanh (with `algo.actor_zero_at_upright` the trunk's
value at the upright-at-rest observation subtracted before the tanh: `ZeroAtUpright`). Critics: [observation,
action] (8) -> 64 ReLU -> 64 ReLU -> 1 (`algo.critic_hidden_sizes` may widen them), with
`algo.critic_layer_norm` a LayerNorm after each hidden Linear. TD3 and DDPG use the deterministic actor; SAC a
tanh-Gaussian one with the same trunk.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import Tensor, nn
from torchrl.data import TensorSpec
from torchrl.modules import (
    MLP,
    AdditiveGaussianModule,
    OrnsteinUhlenbeckProcessModule,
    ProbabilisticActor,
    TanhNormal,
    ValueOperator,
)
from torchrl.objectives import DDPGLoss, LossModule, SACLoss, TD3Loss, ValueEstimators

from rip_torchrl.envs.rotary_pendulum import PRIVILEGED_DIM
from rip_torchrl.interface.observation import OBSERVATION_DIM, OBSERVATION_KEYS
from rip_torchrl.rl.averaging import check_average_tau
from rip_torchrl.rl.soft_update import FusedSoftUpdate

EXPLORATION_NOISES = ("gaussian", "ou")


@dataclass(frozen=True)
class AlgoConfig:
    """`conf/algo/*.yaml`."""

    name: str
    gamma: float
    tau: float
    policy_noise: float
    noise_clip: float
    policy_delay: int
    exploration: str  # "gaussian" (white) or "ou" (Ornstein-Uhlenbeck, temporally correlated)
    exploration_sigma: float  # std of the exploration noise on the normalized action
    exploration_correlation_steps: float  # "ou": correlation time of the noise in env steps
    loss_function: str
    hidden_sizes: tuple[int, ...]
    # Action-smoothness penalties on the actor loss (rip_torchrl/rl/smoothness.py); 0 turns one off.
    smoothness_spatial_weight: float
    smoothness_temporal_weight: float
    smoothness_observation_std: tuple[float, ...]  # spatial perturbation per observation feature
    # LayerNorm after each hidden layer of the critics (not the actor, which is exported as the seed's network).
    critic_layer_norm: bool
    # The evaluated and shipped actor is a Polyak average of the trained one (rl/averaging.py); 1.0 is
    # the trained actor itself.
    actor_average_tau: float
    # Asymmetric actor-critic: the critics also read the env's `privileged` key (true state with the
    # current, the episode's parameters and latency); the actor, which is exported, sees only the observation.
    critic_privileged: bool
    # The critics' hidden layers; empty: the actor's (`hidden_sizes`). Only the actor is exported, so the
    # critics may be wider than the seed's 64-64 at no cost on the microcontroller.
    critic_hidden_sizes: tuple[int, ...]
    # Fine-tuning (init_from): the actor's loss adds anchor_weight * mean (pi(s) - pi_init(s))^2 over the
    # replayed observations, pi_init the init_from agent's averaged actor (rl/fine_tune.py); 0 = off.
    anchor_weight: float
    # The actor outputs exactly 0 V at the upright-at-rest observation (`ZeroAtUpright`); false: the seed's.
    actor_zero_at_upright: bool

    def __post_init__(self) -> None:
        if self.name not in ALGORITHM_TABLE:
            raise ValueError(f"name = {self.name!r}: expected one of {', '.join(ALGORITHM_TABLE)}")
        if not 0 < self.gamma < 1:
            raise ValueError(f"gamma = {self.gamma}: must be in (0, 1)")
        if self.policy_delay < 1:
            raise ValueError(f"policy_delay = {self.policy_delay}: must be >= 1")
        if self.anchor_weight < 0:
            raise ValueError(f"anchor_weight = {self.anchor_weight}: must be >= 0")
        if self.anchor_weight and ALGORITHM_TABLE[self.name].stochastic_actor:
            raise ValueError("anchor_weight: the anchor is for the deterministic actors (td3, ddpg)")
        if self.actor_zero_at_upright and ALGORITHM_TABLE[self.name].stochastic_actor:
            raise ValueError("actor_zero_at_upright: for the deterministic actors (td3, ddpg)")
        if self.exploration not in EXPLORATION_NOISES:
            raise ValueError(f"exploration = {self.exploration!r}: expected one of {', '.join(EXPLORATION_NOISES)}")
        if self.exploration_correlation_steps < 1:
            raise ValueError(f"exploration_correlation_steps = {self.exploration_correlation_steps}: must be >= 1")
        check_average_tau(self.actor_average_tau)
        for key in ("hidden_sizes", "critic_hidden_sizes"):
            sizes = getattr(self, key)
            if any(not isinstance(size, int) or size < 1 for size in sizes) or (key == "hidden_sizes" and not sizes):
                raise ValueError(f"{key} = {list(sizes)}: expected a list of layer widths >= 1")
        for key in ("smoothness_spatial_weight", "smoothness_temporal_weight"):
            if getattr(self, key) < 0:
                raise ValueError(f"{key} = {getattr(self, key)}: must be >= 0")
        std = self.smoothness_observation_std
        if len(std) != OBSERVATION_DIM or any(value < 0 for value in std):
            raise ValueError(
                f"smoothness_observation_std = {list(std)}: expected {OBSERVATION_DIM} values >= 0, "
                "one per observation feature"
            )


def _trunk(in_features: int, out_features: int, hidden_sizes: tuple[int, ...], layer_norm: bool = False) -> MLP:
    # torchrl's MLP defaults to Tanh activations; the seed's networks use ReLU.
    norm = (
        {"norm_class": nn.LayerNorm, "norm_kwargs": [{"normalized_shape": size} for size in hidden_sizes]}
        if layer_norm
        else {}
    )
    return MLP(
        in_features=in_features,
        out_features=out_features,
        num_cells=list(hidden_sizes),
        activation_class=nn.ReLU,
        **norm,
    )


# The observation of the goal: both angles 0 (cosines 1), at rest, after a 0 V step. Upright and at rest is an
# equilibrium of every rig at 0 V (no gravity torque on the upright pendulum, no friction at rest), whatever its
# parameters, so a policy that balances with the arm at the centre outputs 0 V there.
UPRIGHT_AT_REST = tuple(1.0 if key.startswith("cos_") else 0.0 for key in OBSERVATION_KEYS)


class ZeroAtUpright(nn.Module):
    """`trunk(observation) - trunk(UPRIGHT_AT_REST)`: the actor's pre-tanh output, 0 exactly at the goal.

    A TD3 actor learns u(goal) only as well as its critic resolves the tiny costs near upright, and a small
    offset there parks the arm where the offset is balanced by the arm's weak feedback: the QUBE's reference
    outputs 1.5 V at the goal and holds its arm 0.058 rad off centre in every episode (BENCHMARKS.md). The
    subtraction is a constant shift of the output, so the deployed network is the same MLP with its last bias
    moved (`folded`): the ONNX and C contracts do not change."""

    def __init__(self, trunk: MLP) -> None:
        super().__init__()
        self.trunk = trunk

    @staticmethod
    def goal(like: Tensor) -> Tensor:
        """UPRIGHT_AT_REST in `like`'s dtype and device: made in each call, not a buffer, so that the actor's
        state holds the trunk's parameters alone (the losses, the averaged actor and the stacked agents
        handle every tensor of the actor as a parameter)."""
        return torch.tensor(UPRIGHT_AT_REST, dtype=like.dtype, device=like.device)

    def forward(self, observation: Tensor) -> Tensor:
        return self.trunk(observation) - self.trunk(self.goal(observation))

    def folded(self) -> MLP:
        """The same function as one plain MLP: a copy of the trunk with its last bias minus trunk(goal)."""
        trunk = copy.deepcopy(self.trunk)
        last = [module for module in trunk.modules() if isinstance(module, nn.Linear)][-1]
        with torch.no_grad():
            last.bias -= self.trunk(self.goal(last.bias))
        return trunk


def deployable_network(network: nn.Sequential) -> nn.Sequential:
    """The deterministic actor's `Sequential(trunk, Tanh)` as the plain `Sequential(MLP, Tanh)` the export
    writes: a `ZeroAtUpright` trunk folded into its MLP, any other returned as it is."""
    if isinstance(network[0], ZeroAtUpright):
        return nn.Sequential(network[0].folded(), *list(network)[1:])
    return network


def make_actor(algo: AlgoConfig, action_spec: TensorSpec) -> TensorDictModule:
    """The policy: `observation` -> `action` in [-1, 1] (SAC: a tanh-Gaussian ProbabilisticActor)."""
    if ALGORITHM_TABLE[algo.name].stochastic_actor:
        params = TensorDictModule(
            nn.Sequential(_trunk(OBSERVATION_DIM, 2, algo.hidden_sizes), NormalParamExtractor()),
            in_keys=["observation"],
            out_keys=["loc", "scale"],
        )
        return ProbabilisticActor(
            params,
            in_keys=["loc", "scale"],
            spec=action_spec,
            distribution_class=TanhNormal,
            distribution_kwargs={"low": -1.0, "high": 1.0},
            return_log_prob=False,
        )
    trunk = _trunk(OBSERVATION_DIM, 1, algo.hidden_sizes)
    return TensorDictModule(
        nn.Sequential(ZeroAtUpright(trunk) if algo.actor_zero_at_upright else trunk, nn.Tanh()),
        in_keys=["observation"],
        out_keys=["action"],
    )


def critic_in_keys(algo: AlgoConfig) -> list[str]:
    """What the critics read: with `algo.critic_privileged` also the env's `privileged` key."""
    return ["observation", "privileged", "action"] if algo.critic_privileged else ["observation", "action"]


def make_critic(algo: AlgoConfig) -> ValueOperator:
    """Q(observation[, privileged], action) -> `state_action_value` (torchrl's MLP concatenates its inputs).

    LayerNorm (`algo.critic_layer_norm`) keeps the critics' features at unit scale while the
    bootstrapped targets move; without it the deterministic evaluation swung between 1 % and
    96 % from one 5k-frame evaluation to the next and reached 100 % on 1 of 5 seeds within
    150k frames (BENCHMARKS.md).
    """
    in_features = OBSERVATION_DIM + 1 + (PRIVILEGED_DIM if algo.critic_privileged else 0)
    trunk = _trunk(in_features, 1, algo.critic_hidden_sizes or algo.hidden_sizes, layer_norm=algo.critic_layer_norm)
    return ValueOperator(trunk, in_keys=critic_in_keys(algo))


def make_exploration_policy(algo: AlgoConfig, actor: TensorDictModule, action_spec: TensorSpec) -> TensorDictModule:
    """What the collector runs: the actor plus noise (TD3, DDPG) or the actor's own sampling (SAC).

    At 200 Hz a white-noise action averages out within a few steps, long before the arm
    or the pendulum responds (the seed's armature alone lags by 37 ms); Ornstein-Uhlenbeck
    noise held over `exploration_correlation_steps` moves the arm far enough to pump the
    pendulum. OU needs the env's `is_init` flag (`torchrl.envs.InitTracker`) to restart
    the noise at each reset.
    """
    if ALGORITHM_TABLE[algo.name].stochastic_actor:
        return actor
    if algo.exploration == "ou":
        # Discrete OU with dt = 1 step: x' = x - x / tau + s * N(0, 1), stationary std s * sqrt(tau / 2).
        tau = algo.exploration_correlation_steps
        step_std = algo.exploration_sigma * math.sqrt(2.0 / tau)
        noise = OrnsteinUhlenbeckProcessModule(
            spec=action_spec, eps_init=1.0, eps_end=1.0, annealing_num_steps=1, theta=1.0 / tau, sigma=step_std,
            dt=1.0, sigma_min=step_std, n_steps_annealing=1,
        )  # fmt: skip
    else:
        noise = AdditiveGaussianModule(
            spec=action_spec, sigma_init=algo.exploration_sigma, sigma_end=algo.exploration_sigma, annealing_num_steps=1
        )
    return TensorDictSequential(actor, noise)


def make_loss(algo: AlgoConfig, actor: TensorDictModule, critic: ValueOperator, action_spec: TensorSpec):
    """(loss module, soft target updater: TorchRL's `SoftUpdate`, fused into one foreach lerp).

    The loss keys are `loss_actor` and `loss_critic_keys(algo)`.
    """
    loss = ALGORITHM_TABLE[algo.name].loss(algo, _actor_for_loss(algo, actor), critic, action_spec)
    loss.make_value_estimator(ValueEstimators.TD0, gamma=algo.gamma)
    return loss, FusedSoftUpdate(loss, tau=algo.tau)


class _ActorKeepingPrivileged(TensorDictModuleBase):
    """`actor` as the loss sees it with an asymmetric critic. TorchRL's losses build the next state's
    critic input from the actor's in_keys and outputs only, so this declares `privileged` as an input
    too; it computes exactly `actor` (which never reads it) with the same parameters under the same
    names, so checkpoints and the averaged actor see the actor's own layout."""

    def __init__(self, actor: TensorDictModule) -> None:
        super().__init__()
        self.module = actor.module
        self.in_keys = [*actor.in_keys, "privileged"]
        self.out_keys = list(actor.out_keys)
        self._actor = (actor,)  # a tuple: not registered a second time as a submodule

    def forward(self, tensordict: TensorDictBase, *args, **kwargs) -> TensorDictBase:
        return self._actor[0](tensordict, *args, **kwargs)


def _actor_for_loss(algo: AlgoConfig, actor: TensorDictModule) -> TensorDictModuleBase:
    """The actor as the loss sees it: itself, or with `algo.critic_privileged` `_ActorKeepingPrivileged`."""
    return _ActorKeepingPrivileged(actor) if algo.critic_privileged else actor


def critic_loss_keys(algo: AlgoConfig) -> tuple[str, ...]:
    """Loss entries minimized by the critic optimizer (SAC's temperature included)."""
    return ALGORITHM_TABLE[algo.name].critic_keys


def make_critic_loss(algo: AlgoConfig, loss: LossModule) -> Callable[[TensorDictBase], dict[str, Tensor]]:
    """The critics' loss terms (`critic_loss_keys(algo)`) alone, for the steps between delayed actor updates.

    TD3's full loss also runs the actor and both critics on the sampled observations for the
    actor's term; on the critic-only steps that work would be thrown away.
    """
    return ALGORITHM_TABLE[algo.name].critic_loss(loss)


def critic_parameters(algo: AlgoConfig, loss: LossModule) -> list[torch.nn.Parameter]:
    return ALGORITHM_TABLE[algo.name].critic_parameters(loss)


def actor_parameters(loss: LossModule) -> list[torch.nn.Parameter]:
    return list(loss.actor_network_params.values(True, True))


def _td3_loss(
    algo: AlgoConfig, actor: TensorDictModuleBase, critic: ValueOperator, action_spec: TensorSpec
) -> LossModule:
    return TD3Loss(actor, critic, action_spec=action_spec, num_qvalue_nets=2, policy_noise=algo.policy_noise,
                   noise_clip=algo.noise_clip, loss_function=algo.loss_function)  # fmt: skip


def _ddpg_loss(algo: AlgoConfig, actor: TensorDictModuleBase, critic: ValueOperator, _: TensorSpec) -> LossModule:
    return DDPGLoss(actor, critic, loss_function=algo.loss_function, delay_actor=True, delay_value=True)


def _sac_loss(
    algo: AlgoConfig, actor: TensorDictModuleBase, critic: ValueOperator, action_spec: TensorSpec
) -> LossModule:
    loss = SACLoss(actor, critic, num_qvalue_nets=2, loss_function=algo.loss_function, action_spec=action_spec)
    # SACLoss makes its target entropy a buffer on first use; made inside the compiled update, the
    # buffer never reaches the module and the next state_dict() (a checkpoint) raises.
    loss.target_entropy  # noqa: B018
    return loss


def _sac_critic_loss(loss: LossModule) -> Callable[[TensorDictBase], dict[str, Tensor]]:
    keys = ALGORITHM_TABLE["sac"].critic_keys  # SAC's temperature loss needs the actor's log-probabilities
    return lambda sample: {key: value for key, value in loss(sample).items() if key in keys}


@dataclass(frozen=True)
class Algorithm:
    """What one algorithm chooses; everything else (networks, update, averaging) is shared."""

    stochastic_actor: bool  # SAC: a tanh-Gaussian actor that samples its own exploration
    loss: Callable[[AlgoConfig, TensorDictModuleBase, ValueOperator, TensorSpec], LossModule]  # TorchRL's loss
    critic_keys: tuple[str, ...]  # the loss terms the critic optimizer minimizes
    critic_loss: Callable[[LossModule], Callable[[TensorDictBase], dict[str, Tensor]]]  # those terms alone
    critic_parameters: Callable[[LossModule], list[torch.nn.Parameter]]  # what the critic optimizer steps


ALGORITHM_TABLE: dict[str, Algorithm] = {
    "td3": Algorithm(
        stochastic_actor=False, loss=_td3_loss, critic_keys=("loss_qvalue",),
        critic_loss=lambda loss: lambda sample: {"loss_qvalue": loss.value_loss(sample)[0]},
        critic_parameters=lambda loss: list(loss.qvalue_network_params.values(True, True)),
    ),
    "ddpg": Algorithm(
        stochastic_actor=False, loss=_ddpg_loss, critic_keys=("loss_value",),
        critic_loss=lambda loss: lambda sample: {"loss_value": loss.loss_value(sample)[0]},
        critic_parameters=lambda loss: list(loss.value_network_params.values(True, True)),
    ),
    "sac": Algorithm(
        stochastic_actor=True, loss=_sac_loss, critic_keys=("loss_qvalue", "loss_alpha"), critic_loss=_sac_critic_loss,
        critic_parameters=lambda loss: [*loss.qvalue_network_params.values(True, True), loss.log_alpha],
    ),
}  # fmt: skip
