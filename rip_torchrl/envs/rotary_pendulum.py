"""`RotaryPendulumEnv`: the TorchRL adapter joining the plant (physics) and the task.

Keys (each with the env's batch dims in front):
- `state` [5]: true plant state [theta, phi, dtheta, dphi, current] (rad, rad/s, A);
- `arm_angle`, `pendulum_angle`, `arm_velocity`, `pendulum_velocity` [1]: what
  the sensors report (equal to the true state with ideal sensors);
- `previous_action` [1]: the action of the step before (u_{k-1} of eq. 16), 0 at reset;
- `voltage` [1]: the voltage the amplifier applied during the step that led here (V);
- `step_count` [1]: steps since reset;
- `action` [1] in [-1, 1] (values outside are clipped); motor voltage = action * max_voltage;
- `sensor_angles`, `sensor_velocities` [2]: the velocity estimator's memory (non-ideal sensors only);
- `action_queue` [delay]: actions waiting to be applied (action delay only);
- `applied_action` [1]: the action the amplifier applied at the end of the last period (latency only);
- `privileged` [PRIVILEGED_DIM]: what a critic may know and the actor may not (asymmetric actor-critic):
  the true state as `TRUE_STATE_KEYS` [sin theta, cos theta, dtheta, sin phi, cos phi, dphi, current], the episode's
  parameters as physical / nominal - 1 [len(PHYSICAL_KEYS)], and its latency as a fraction of the period [1];
- `curriculum_start` [1] bool: the episode's initial state came from a training curriculum
  (`task.reset.UprightCurriculum`), not the seed's reset; written at reset, the same every step after.

Latency: the voltage computed from the measurement at t_k reaches the motor `latency` seconds later
(whole RK4 substeps, drawn per episode from `latency` = (low, high)); until then the previous period's
voltage is held. A whole-step `action_delay` comes on top of it.

An episode is truncated after `episode_time / period` steps and terminated when
the arm leaves its hardware travel +-arm.limit.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TypeVar

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from rip_torchrl.plant.dynamics import PHYSICAL_KEYS, Coefficients, coefficients_from_physical, physical_vector
from rip_torchrl.plant.params import PlantParams
from rip_torchrl.plant.sensors import SensorModel
from rip_torchrl.plant.simulator import MotorModel, Simulator, StepTerms
from rip_torchrl.task.randomization import DomainRandomization
from rip_torchrl.task.reset import ResetDistribution
from rip_torchrl.task.reward import RewardWeights, SwingUpReward

Drawn = TypeVar("Drawn", torch.Tensor, tuple[torch.Tensor, ...])  # what `_blockwise` concatenates
MEASURED_KEYS = ("arm_angle", "pendulum_angle", "arm_velocity", "pendulum_velocity")
# The true state at the front of `privileged`, in order.
TRUE_STATE_KEYS = (
    "sin_arm_angle",
    "cos_arm_angle",
    "arm_velocity",
    "sin_pendulum_angle",
    "cos_pendulum_angle",
    "pendulum_velocity",
    "current",
)
PRIVILEGED_DIM = len(TRUE_STATE_KEYS) + len(PHYSICAL_KEYS) + 1


class RotaryPendulumEnv(EnvBase):
    """Batched rotary inverted pendulum.

    Args:
        plant: nominal plant parameters (`load_plant("seed_rip")`).
        reward: weights of eq. 20 (`conf/reward/`).
        batch_size: leading batch shape, e.g. `()` or `(16,)`.
        period: control period Ts (s). episode_time: Tf (s).
        substeps, motor_model: integration options of `Simulator`; compile_dynamics: its
            `compile` (TorchRL's env metaclass reserves the name `compile`).
        reset: initial-state distribution (default: the seed's).
        sensors: measurement model (default: ideal).
        action_delay: the action is applied this many steps late (0 = none).
        latency: (low, high) s, at most one period: each episode's measurement-to-actuation latency is
            drawn uniformly from the whole substeps in this range (default: none).
        randomization: per-episode parameter randomization and Coulomb friction (default: off).
        dtype: float32 or float64 for state and observations.
        seed: seed of the env's own `torch.Generator`.
    """

    batch_locked = True

    @staticmethod
    def episode_steps(episode_time: float, period: float) -> int:
        """Steps before truncation, `episode_time / period`: a whole number >= 1, else ValueError."""
        steps = round(episode_time / period)
        if steps < 1 or not math.isclose(steps * period, episode_time, rel_tol=1e-9):
            raise ValueError(f"episode_time = {episode_time} s is not a whole number of periods of {period} s")
        return steps

    def __init__(
        self,
        plant: PlantParams,
        reward: RewardWeights,
        *,
        batch_size: Sequence[int] | torch.Size = (),
        period: float = 0.005,
        episode_time: float = 5.0,
        substeps: int = 4,
        motor_model: MotorModel = "auto",
        compile_dynamics: bool = False,
        reset: ResetDistribution | None = None,
        sensors: SensorModel | None = None,
        action_delay: int = 0,
        latency: Sequence[float] = (0.0, 0.0),
        randomization: DomainRandomization | None = None,
        dtype: torch.dtype = torch.float32,
        seed: int | None = None,
    ) -> None:
        if any(size < 1 for size in batch_size):
            raise ValueError(f"batch_size = {tuple(batch_size)}: every dimension must be >= 1")
        super().__init__(batch_size=torch.Size(batch_size), device="cpu")
        if dtype not in (torch.float32, torch.float64):
            raise ValueError(f"dtype = {dtype}: expected torch.float32 or torch.float64")
        if action_delay < 0:
            raise ValueError(f"action_delay = {action_delay}: must be >= 0 steps")
        max_steps = self.episode_steps(episode_time, period)
        self.plant = plant
        self.simulator = Simulator(plant, period=period, substeps=substeps, motor_model=motor_model)
        self.latency_substeps = self._latency_range(latency, period, self.simulator.substep)
        self.reward_function = SwingUpReward(reward)
        self.reset_distribution = reset or ResetDistribution()
        self.sensors = sensors or SensorModel()
        self.action_delay = action_delay
        self.randomization = randomization or DomainRandomization()
        self.period = period
        self.max_steps = max_steps
        self.state_dtype = dtype
        self._nominal_physical = physical_vector(plant, dtype=torch.float64)
        self._coefficients = self._lump(self._nominal_physical.expand(*self.batch_size, -1))
        self.step_terms = self.simulator.terms(self._coefficients)
        self._parameter_offsets = torch.zeros(*self.batch_size, len(PHYSICAL_KEYS), dtype=dtype)
        self._latency = torch.full(tuple(self.batch_size), self.latency_substeps[0], dtype=torch.int64)
        self._count_phase = torch.full((*self.batch_size, 2), self.sensors.count_phase, dtype=dtype)
        # One generator for the whole batch, or one per block of rows (`seed_blocks`).
        self._generators = [torch.Generator()]
        self.compile_dynamics = compile_dynamics
        # One fused kernel for plant, termination and reward: the env step's
        # eager overhead is otherwise several times the RK4 work at small batch.
        self._transition = (
            torch.compile(self._transition_eager, fullgraph=True, dynamic=False)
            if compile_dynamics
            else self._transition_eager
        )
        self._make_specs()
        self.set_seed(0 if seed is None else seed)

    @staticmethod
    def _latency_range(latency: Sequence[float], period: float, substep: float) -> tuple[int, int]:
        low, high = (float(value) for value in latency)
        if not (math.isfinite(low) and math.isfinite(high) and 0.0 <= low <= high <= period * (1 + 1e-9)):
            raise ValueError(f"latency = [{low}, {high}] s: need 0 <= low <= high <= the period {period} s")
        return round(low / substep), round(high / substep)

    @property
    def has_latency(self) -> bool:
        return self.latency_substeps[1] > 0

    @property
    def count_phase_per_episode(self) -> torch.Tensor:
        """Each env row's encoder count phases [*batch, 2] (arm, pendulum; in counts), drawn at reset when
        `sensors.random_count_phase`, else the fixed `sensors.count_phase`."""
        return self._count_phase

    @property
    def latency_per_episode(self) -> torch.Tensor:
        """Each env row's current latency in RK4 substeps (drawn at reset), int64 [*batch]."""
        return self._latency

    # ---------------------------------------------------------------- specs
    def _make_specs(self) -> None:
        shape = self.batch_size
        dtype = self.state_dtype
        observation = {
            "state": Unbounded((*shape, 5), dtype=dtype),
            **{key: Unbounded((*shape, 1), dtype=dtype) for key in MEASURED_KEYS},
            "previous_action": Bounded(-1.0, 1.0, (*shape, 1), dtype=dtype),
            "voltage": Unbounded((*shape, 1), dtype=dtype),
            "step_count": Bounded(0, self.max_steps, (*shape, 1), dtype=torch.int64),
        }
        if not self.sensors.ideal:
            observation["sensor_angles"] = Unbounded((*shape, 2), dtype=dtype)
            observation["sensor_velocities"] = Unbounded((*shape, 2), dtype=dtype)
        if self.action_delay:
            observation["action_queue"] = Bounded(-1.0, 1.0, (*shape, self.action_delay), dtype=dtype)
        if self.has_latency:
            observation["applied_action"] = Bounded(-1.0, 1.0, (*shape, 1), dtype=dtype)
        observation["privileged"] = Unbounded((*shape, PRIVILEGED_DIM), dtype=dtype)
        observation["curriculum_start"] = Categorical(2, (*shape, 1), dtype=torch.bool)
        self.observation_spec = Composite(observation, shape=shape)
        self.action_spec = Bounded(-1.0, 1.0, (*shape, 1), dtype=dtype)
        self.reward_spec = Unbounded((*shape, 1), dtype=dtype)
        self.done_spec = Composite(
            {key: Categorical(2, (*shape, 1), dtype=torch.bool) for key in ("done", "terminated", "truncated")},
            shape=shape,
        )

    def _set_seed(self, seed: int | None) -> None:
        self._generators = [torch.Generator().manual_seed(int(seed) if seed is not None else torch.seed())]

    def seed_blocks(self, seeds: Sequence[int]) -> None:
        """Seed the batch as `len(seeds)` equal blocks of consecutive rows, block b drawing all its randomness
        (resets, parameters, latency, sensor noise) from a generator of its own seeded `seeds[b]`, in the order an
        env of the block's size seeded `seeds[b]` draws it: each block runs as that env would. One batched env
        then evaluates several seeds' resets in one rollout (`train.vectorized_seeds`)."""
        rows = self.batch_size.numel()
        if len(self.batch_size) != 1 or not seeds or rows % len(seeds):
            raise ValueError(f"seed_blocks: {len(seeds)} seeds do not split batch_size {tuple(self.batch_size)} "
                             f"into equal blocks of rows")  # fmt: skip
        self._generators = [torch.Generator().manual_seed(int(seed)) for seed in seeds]

    def _blockwise(self, draw: Callable[[int, int, torch.Generator], Drawn], mask: torch.Tensor | None) -> Drawn:
        """`draw(start, count, generator)` over the rows being drawn (the `mask` rows, every row if None), each
        generator block drawing its own rows from its own generator; `start` is the block's first row among
        them. The parts are concatenated in row order."""
        rows = self.batch_size.numel() if mask is None else int(mask.sum())
        if len(self._generators) == 1:
            return draw(0, rows, self._generators[0])
        blocks = len(self._generators)
        counts = [rows // blocks] * blocks if mask is None else mask.reshape(blocks, -1).sum(-1).tolist()
        parts, start = [], 0
        for count, generator in zip(counts, self._generators, strict=True):
            parts.append(draw(start, count, generator))
            start += count
        if isinstance(parts[0], tuple):
            return tuple(torch.cat(drawn) for drawn in zip(*parts, strict=True))
        return torch.cat(parts)

    def _lump(self, physical: torch.Tensor) -> Coefficients:
        return Coefficients(*(value.to(self.state_dtype) for value in coefficients_from_physical(physical)))

    @property
    def coefficients(self) -> Coefficients:
        """The lumped plant constants in use, one row per env (domain randomization changes them at reset)."""
        return self._coefficients

    def replay_plants(self, coefficients: Coefficients, latency_substeps: torch.Tensor) -> None:
        """Fly every row on the given lumped plant and latency [*batch] until the next randomized reset: how a
        recorded episode is replayed. The motor model each step runs follows these plants, as after a reset."""
        self._coefficients = coefficients
        self.step_terms = self.simulator.terms(coefficients)
        self._latency = latency_substeps

    # ---------------------------------------------------------------- reset
    def _reset(self, tensordict: TensorDictBase | None, **kwargs) -> TensorDictBase:
        # TorchRL hands a partial reset only the "_reset" mask and merges the
        # rows we return into the old tensordict; rows outside the mask are
        # placeholders. Random draws are made for the reset rows only.
        shape = self.batch_size
        mask = None
        if tensordict is not None and "_reset" in tensordict:
            mask = tensordict["_reset"].reshape(shape)
            if mask.all():
                mask = None
        count = shape.numel() if mask is None else int(mask.sum())
        fresh_state, from_curriculum = self._blockwise(
            lambda _, rows, generator: self.reset_distribution.sample(torch.Size([rows]), generator, self.state_dtype),
            mask,
        )
        if self.randomization.enabled:
            nominal = self._nominal_physical
            physical = self._blockwise(
                lambda _, rows, generator: self.randomization.sample(nominal, torch.Size([rows]), generator), mask
            )
            self._reset_coefficients(physical, mask)
            offsets = (physical / self._nominal_physical - 1.0).to(self.state_dtype)
            self._parameter_offsets = self._merged(self._parameter_offsets, offsets, mask)
        if self.randomization.draws_coulomb_friction:
            fraction = self._blockwise(lambda _, rows, generator: self.randomization.sample_coulomb_friction(
                torch.Size([rows]), generator), mask).to(self.state_dtype)  # fmt: skip
            k = self._coefficients  # the episode's plant: the torque scales of COULOMB_JOINTS
            scale = torch.stack((k.torque_constant * k.max_voltage / k.resistance, k.gravity_torque), dim=-1)
            friction = fraction * (scale.reshape(-1, 2) if mask is None else scale[mask])
            self._coefficients = k._replace(
                arm_coulomb_friction=self._merged(k.arm_coulomb_friction, friction[:, 0], mask),
                pendulum_coulomb_friction=self._merged(k.pendulum_coulomb_friction, friction[:, 1], mask),
            )
        if self.randomization.enabled or self.randomization.draws_coulomb_friction:
            # once per reset, not per step: which terms the episodes' plants need (a host sync)
            self.step_terms = self.simulator.terms(self._coefficients)
        low, high = self.latency_substeps
        if high > low:
            latency = self._blockwise(lambda _, rows, generator: torch.randint(low, high + 1, (rows,),
                                                                               generator=generator), mask)  # fmt: skip
            self._latency = self._merged(self._latency, latency, mask)
        if self.sensors.draws_count_phase:
            phase = self._blockwise(lambda _, rows, generator: self.sensors.draw_count_phases(
                rows, generator, self.state_dtype), mask)  # fmt: skip
            self._count_phase = self._merged(self._count_phase, phase, mask)
        fresh = TensorDict(self._initial_outputs(fresh_state, mask), batch_size=[count])
        fresh["privileged"] = self._privileged(fresh_state, mask)
        fresh["curriculum_start"] = from_curriculum.reshape(count, 1)
        if mask is None:
            return fresh.reshape(shape)
        out = TensorDict(
            {key: torch.zeros(*shape, *value.shape[1:], dtype=value.dtype) for key, value in fresh.items()},
            batch_size=shape,
        )
        out[mask] = fresh
        return out

    def _merged(self, current: torch.Tensor, fresh: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        """`current` [*batch, ...] with the reset rows (`mask`, all if None) replaced by `fresh` [count, ...]."""
        if mask is None:
            return fresh.reshape((*self.batch_size, *fresh.shape[1:]))
        current = current.clone()
        current[mask] = fresh
        return current

    def _reset_coefficients(self, physical: torch.Tensor, mask: torch.Tensor | None) -> None:
        fresh = self._lump(physical)
        self._coefficients = Coefficients(
            *(self._merged(current, new, mask) for current, new in zip(self._coefficients, fresh, strict=True))
        )

    def _privileged(self, state: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """`privileged` for states [..., 5] of every env row (or of the reset rows `mask`)."""
        offsets, latency = self._parameter_offsets, self._latency
        if mask is not None:
            offsets, latency = offsets[mask], latency[mask]
        elif state.dim() == 2 and len(self.batch_size) != 1:  # a full reset's flat batch of states
            offsets, latency = offsets.reshape(-1, len(PHYSICAL_KEYS)), latency.reshape(-1)
        offsets = offsets.expand(*state.shape[:-1], -1)
        latency = (latency.to(state.dtype) / self.simulator.substeps).expand(state.shape[:-1]).unsqueeze(-1)
        theta, phi, dtheta, dphi, current = state.unsqueeze(-1).unbind(-2)
        true_state = (theta.sin(), theta.cos(), dtheta, phi.sin(), phi.cos(), dphi, current)  # TRUE_STATE_KEYS
        return torch.cat((*true_state, offsets, latency), dim=-1)

    def _initial_outputs(self, state: torch.Tensor, mask: torch.Tensor | None) -> dict[str, torch.Tensor]:
        """Outputs at reset for a flat batch of initial states [n, 5] of the rows `mask` (every row if None)."""
        n, dtype = state.shape[0], self.state_dtype
        zeros = torch.zeros(n, 1, dtype=dtype)
        outputs = {
            "state": state,
            "previous_action": zeros,
            "voltage": zeros,
            "step_count": torch.zeros(n, 1, dtype=torch.int64),
        }
        if self.sensors.ideal:
            angles, velocities = state[:, 0:2], state[:, 2:4]
        else:
            angles = self._measured_angles(state[:, 0:2], mask)
            velocities = torch.zeros_like(angles)
            outputs["sensor_angles"] = angles
            outputs["sensor_velocities"] = velocities
        outputs.update(self._measured(angles, velocities))
        if self.action_delay:
            outputs["action_queue"] = torch.zeros(n, self.action_delay, dtype=dtype)
        if self.has_latency:
            outputs["applied_action"] = zeros
        return outputs

    def _measured_angles(self, angles: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        """The encoders' reading of true angles [rows, 2] (the `mask` rows, every row if None) at each row's
        count phase."""
        phase = (self._count_phase if mask is None else self._count_phase[mask]).reshape(angles.shape)
        if len(self._generators) == 1:  # also a batch of any shape
            return self.sensors.measure_angles(angles, self._generators[0], phase)
        return self._blockwise(
            lambda start, rows, generator: self.sensors.measure_angles(
                angles[start : start + rows], generator, phase[start : start + rows]
            ),
            mask,
        )

    @staticmethod
    def _measured(angles: torch.Tensor, velocities: torch.Tensor) -> dict[str, torch.Tensor]:
        return {
            "arm_angle": angles[..., 0:1],
            "pendulum_angle": angles[..., 1:2],
            "arm_velocity": velocities[..., 0:1],
            "pendulum_velocity": velocities[..., 1:2],
        }

    # ----------------------------------------------------------------- step
    def _transition_eager(
        self,
        state: torch.Tensor,
        applied_action: torch.Tensor,
        action: torch.Tensor,
        previous_action: torch.Tensor,
        k: Coefficients,
        held_action: torch.Tensor | None,
        held_substeps: torch.Tensor | None,
        terms: StepTerms,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(next state, voltage, terminated, reward) for one period; `held_action` applies for the
        first `held_substeps` substeps (latency)."""
        voltage = applied_action * k.max_voltage.unsqueeze(-1)
        held_voltage = None if held_action is None else (held_action * k.max_voltage.unsqueeze(-1)).squeeze(-1)
        next_state = self.simulator.step(state, voltage.squeeze(-1), k, held_voltage, held_substeps, terms)
        terminated = next_state[..., 0:1].abs() > self.plant.arm.limit
        reward = self.reward_function(next_state, action, previous_action, terminated, state, k)
        return next_state, voltage, terminated, reward

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict["action"]
        state = tensordict["state"]
        if action.shape != (*self.batch_size, 1):
            raise ValueError(
                f"RotaryPendulumEnv.step: 'action' has shape {list(action.shape)}: expected {[*self.batch_size, 1]}"
            )
        if not bool(torch.isfinite(action).all()):
            raise ValueError(f"RotaryPendulumEnv.step: 'action' holds a non-finite value: {action.flatten()[:8]}")
        if not bool(torch.isfinite(state).all()):
            raise ValueError(f"RotaryPendulumEnv.step: 'state' holds a non-finite value: {state.reshape(-1, 5)[:4]}")
        action = action.clamp(-1.0, 1.0)
        out = {}
        if self.action_delay:
            queue = tensordict["action_queue"]
            applied = queue[..., 0:1]
            out["action_queue"] = torch.cat((queue[..., 1:], action), dim=-1)
        else:
            applied = action
        held_action, held_substeps = None, None
        if self.has_latency:
            held_action, held_substeps = tensordict["applied_action"], self._latency
            out["applied_action"] = applied
        next_state, voltage, terminated, reward = self._transition(
            state,
            applied,
            action,
            tensordict["previous_action"],
            self._coefficients,
            held_action,
            held_substeps,
            self.step_terms,
        )
        if not bool(torch.isfinite(next_state).all()):
            rows = (~torch.isfinite(next_state).all(-1)).reshape(-1).nonzero().flatten()[:4].tolist()
            raise ValueError(
                f"RotaryPendulumEnv.step: non-finite next state from a finite one in rows {rows} (a state far "
                f"outside the plant's range, e.g. {state.reshape(-1, 5)[rows[0]].tolist()})"
            )
        if self.sensors.ideal:
            angles, velocities = next_state[..., 0:2], next_state[..., 2:4]
        else:
            angles = self._measured_angles(next_state[..., 0:2], None)
            velocities = self.sensors.estimate_velocities(
                angles, tensordict["sensor_angles"], tensordict["sensor_velocities"], self.period
            )
            out["sensor_angles"] = angles
            out["sensor_velocities"] = velocities
        step_count = tensordict["step_count"] + 1
        truncated = step_count >= self.max_steps
        out.update(
            state=next_state,
            previous_action=action,
            voltage=voltage,
            step_count=step_count,
            reward=reward,
            terminated=terminated,
            truncated=truncated,
            done=terminated | truncated,
            privileged=self._privileged(next_state),
            curriculum_start=tensordict["curriculum_start"],
            **self._measured(angles, velocities),
        )
        return TensorDict(out, batch_size=self.batch_size)
