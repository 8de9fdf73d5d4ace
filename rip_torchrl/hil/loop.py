"""Hardware-in-the-loop: the Python plant in lock-step with the firmware over the serial link.

Each control period the host measures the simulated plant like the env's sensor model does (encoder counts,
optional noise), sends the counts in a SENSOR frame, waits for the firmware's ACTION frame, and integrates
the plant over one period with the voltage the firmware applied. Each episode may fly its own plant
parameters, latency and action delay (`EpisodeConditions`, drawn by the env exactly as `rip-eval` draws
them), so the realistic model and the stress test run through the firmware too. The firmware computes the observation,
velocity estimate, policy and safety logic itself; the host only stands in for the motor and the encoders.
Trajectories are recorded in `rip_torchrl.evaluation.rollout.Trajectories`, so `rip-eval`'s metrics apply.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import torch
from torch import Tensor

from rip_torchrl.envs.rotary_pendulum import RotaryPendulumEnv
from rip_torchrl.errors import RipError
from rip_torchrl.evaluation.rollout import Trajectories
from rip_torchrl.hil.constants import FirmwareConstants
from rip_torchrl.hil.link import LinkError, SerialLink
from rip_torchrl.hil.protocol import (
    Action,
    Command,
    Excite,
    Fault,
    FaultReport,
    Mode,
    Ready,
    Record,
    Sensor,
    State,
    Status,
    Telemetry,
)
from rip_torchrl.interface.observation import OBSERVATION_DIM
from rip_torchrl.plant.dynamics import Coefficients

REPLY_TIMEOUT = 10.0  # s of wall clock per step: only a guard against a dead firmware, never a measurement


class HilError(RipError, RuntimeError):
    """The firmware does not match the host's config, or refused a command."""


@dataclass(frozen=True)
class EpisodeConditions:
    """The plant one episode flies: lumped coefficients (scalar tensors), the latency in RK4 substeps
    (the previous voltage holds that long into each period), the whole-step action delay and the encoders'
    count phases (arm, pendulum; None: the env's fixed `sensors.count_phase`)."""

    coefficients: Coefficients
    latency_substeps: int = 0
    action_delay: int = 0
    count_phase: tuple[float, float] | None = None


def seeded_conditions(env: RotaryPendulumEnv) -> tuple[Tensor, list[EpisodeConditions]]:
    """The initial states [N, 5] and per-episode conditions of the batched `env` ([N]) after its reset,
    which it draws from its seed: the same episodes `rip-eval` runs on that env config and seed."""
    initial = env.reset()["state"]
    latency, phase = env.latency_per_episode, env.count_phase_per_episode
    conditions = [
        EpisodeConditions(
            Coefficients(*(value[row] for value in env.coefficients)),
            int(latency[row]),
            env.action_delay,
            (float(phase[row, 0]), float(phase[row, 1])),
        )
        for row in range(initial.shape[0])
    ]
    return initial, conditions


@dataclass
class HilEpisode:
    """One episode. states [T+1, 5] true plant states; actions, voltages [T] as the firmware applied them;
    observations [T, 7] as the firmware computed them (from its telemetry); firmware_states [T] (`State`)."""

    states: Tensor
    actions: Tensor
    voltages: Tensor
    observations: Tensor
    firmware_states: Tensor
    terminated: bool
    faults: list[FaultReport] = field(default_factory=list)
    records: list[Record] = field(default_factory=list)  # the firmware's RECORD frames, if it was recording

    @property
    def steps(self) -> int:
        return self.actions.shape[0]


def check_firmware(ready: Ready, constants: FirmwareConstants) -> None:
    """The firmware must be built from the same plant and sensor constants as the host's plant."""
    if ready.config_id != constants.config_id:
        raise HilError(
            f"firmware built for other constants: its config id 0x{ready.config_id:08x} "
            f"({ready.counts_per_revolution} counts/rev, Ts {ready.period_us} us, {ready.max_voltage} V, "
            f"arm limit {ready.arm_limit:.4f} rad), host 0x{constants.config_id:08x} "
            f"({constants.counts_per_revolution} counts/rev, Ts {constants.period_us} us, "
            f"{constants.max_voltage} V, arm limit {constants.arm_limit:.4f} rad): rebuild with the same CONFIG"
        )


class HilSession:
    """Episodes over one link to the firmware that sent `ready`. `env` supplies the plant (simulator,
    nominal coefficients, sensor model, episode length, arm limit); `seed` seeds the sensor noise."""

    def __init__(self, link: SerialLink, ready: Ready, env: RotaryPendulumEnv, seed: int = 0,
                 record: bool = False) -> None:  # fmt: skip
        if env.batch_size != torch.Size([]):
            raise ValueError(f"HilSession: env batch_size must be (), got {tuple(env.batch_size)}")
        if env.sensors.counts_per_revolution == 0:
            raise HilError("the env has ideal sensors; the firmware reads encoder counts (use env=sim2real)")
        period_us = round(env.period * 1e6)
        if (ready.counts_per_revolution, ready.period_us) != (env.sensors.counts_per_revolution, period_us):
            raise HilError(
                f"firmware reads {ready.counts_per_revolution} counts/rev at Ts {ready.period_us} us, the env's "
                f"sensors {env.sensors.counts_per_revolution} counts/rev at {period_us} us: rebuild the firmware"
            )
        self.link = link
        self.ready = ready
        self.env = env
        self.generator = torch.Generator().manual_seed(seed)
        self.resolution = env.sensors.resolution
        self.telemetry_sink: Callable[[Telemetry], None] | None = None  # e.g. rip-monitor's printer
        self._expect(self.link.command(Command.RESET), "RESET")
        self._expect(self.link.command(Command.MODE, Mode.HIL), "MODE HIL")
        self._expect(self.link.command(Command.TELEMETRY, 1), "TELEMETRY 1")
        self.record = record
        self._expect(self.link.command(Command.RECORD, int(record)), f"RECORD {int(record)}")

    def _expect(self, status, what: str) -> None:
        if not status.accepted:
            raise HilError(
                f"firmware refused {what}: state {State(status.state).name}, faults {Fault(status.faults)!r}"
            )

    def counts(self, state: Tensor, count_phase: Tensor | None = None) -> tuple[int, int]:
        """Encoder counts of the plant state as the env's sensor model measures it (at `count_phase` [2], arm and
        pendulum, if given)."""
        measured = self.env.sensors.measure_angles(state[0:2], self.generator, count_phase)
        arm, pendulum = torch.round(measured / self.resolution).to(torch.int64).tolist()
        return arm, pendulum

    def exchange(
        self, step: int, state: Tensor, count_phase: Tensor | None = None
    ) -> tuple[Action, Telemetry, list[FaultReport], Record | None]:
        """One lock-step: counts out, the firmware's ACTION (and its telemetry, fault reports, record) back."""
        arm, pendulum = self.counts(state, count_phase)
        self.link.send(Sensor(step, arm, pendulum))
        action: Action | None = None
        telemetry: Telemetry | None = None
        record: Record | None = None
        faults: list[FaultReport] = []
        while action is None or telemetry is None or (self.record and record is None):
            message = self.link.receive(REPLY_TIMEOUT)
            if message is None:
                raise LinkError(f"step {step}: no reply from the firmware within {REPLY_TIMEOUT} s")
            if isinstance(message, Action) and message.step == step:
                action = message
            elif isinstance(message, Telemetry) and message.step == step:
                telemetry = message
                if self.telemetry_sink is not None:
                    self.telemetry_sink(message)
            elif isinstance(message, Record) and message.step == step:
                record = message
            elif isinstance(message, FaultReport):
                faults.append(message)
        return action, telemetry, faults, record

    def run_episode(
        self,
        initial_state: Tensor,
        steps: int | None = None,
        stop_on_termination: bool = True,
        voltage_override: Callable[[int, Tensor], float | None] | None = None,
        conditions: EpisodeConditions | None = None,
        excitation: Excite | None = None,
    ) -> HilEpisode:
        """Reset and arm the firmware, then run `steps` (default: the env's episode length) periods from
        `initial_state` [5] on `conditions` (default: the env's nominal plant, no latency or delay). The
        episode ends when the arm leaves its travel, as in the env, unless `stop_on_termination` is False.
        `voltage_override(step, state)` may replace the firmware's voltage (a disturbance that drives the
        arm past its limit, for the safety path). `voltages` records what the firmware commanded. With
        `excitation` the firmware is started by that EXCITE request instead of ARM: it drives the plant open loop
        and returns to IDLE after the request's duration."""
        env = self.env
        steps = env.max_steps if steps is None else steps
        if conditions is None:
            conditions = EpisodeConditions(Coefficients(*(value.reshape(()) for value in env.coefficients)))
        held_substeps = torch.tensor(conditions.latency_substeps)
        count_phase = (
            None if conditions.count_phase is None else torch.tensor(conditions.count_phase, dtype=env.state_dtype)
        )
        # The firmware sets a duty cycle for the nominal supply; the motor sees it on this episode's supply.
        supply_ratio = float(conditions.coefficients.max_voltage) / env.plant.motor.max_voltage
        # The voltages on their way to the motor: the head is the one applied this period.
        queue = [0.0] * (conditions.action_delay + 1)
        self._expect(self.link.command(Command.RESET), "RESET")
        if excitation is None:
            self._expect(self.link.command(Command.ARM), "ARM")
        else:
            self.link.send(excitation)
            self._expect(self.link.wait_for(Status, REPLY_TIMEOUT), f"EXCITE {excitation}")
        state = initial_state.to(env.state_dtype).clone()
        states, actions, voltages, observations, firmware_states = [state], [], [], [], []
        faults: list[FaultReport] = []
        records: list[Record] = []
        terminated = False
        for step in range(steps):
            action, telemetry, step_faults, record = self.exchange(step, state, count_phase)
            faults += step_faults
            records += [record] if record is not None else []
            voltage = action.voltage
            if voltage_override is not None and (override := voltage_override(step, state)) is not None:
                voltage = override
            held = torch.tensor(queue[0], dtype=env.state_dtype)
            queue = [*queue[1:], voltage * supply_ratio]
            state = env.simulator.step(
                state, torch.tensor(queue[0], dtype=env.state_dtype), conditions.coefficients, held, held_substeps
            )
            states.append(state)
            actions.append(action.action)
            voltages.append(voltage)
            observations.append(telemetry.observation)
            firmware_states.append(action.state)
            terminated = terminated or bool(state[0].abs() > env.plant.arm.limit)
            if terminated and stop_on_termination:
                break
        self.link.command(Command.DISARM)
        return HilEpisode(
            states=torch.stack(states),
            actions=torch.tensor(actions, dtype=torch.float32),
            voltages=torch.tensor(voltages, dtype=torch.float32),
            observations=torch.tensor(observations, dtype=torch.float32).reshape(-1, OBSERVATION_DIM),
            firmware_states=torch.tensor(firmware_states, dtype=torch.int64),
            terminated=terminated,
            faults=faults,
            records=records,
        )


def trajectories(episodes: list[HilEpisode], period: float, steps: int) -> Trajectories:
    """Episodes of up to `steps` periods as `rip-eval`'s batched `Trajectories`; the rows of an episode
    that ended early are padded with its last state and marked invalid."""
    count = len(episodes)
    states = torch.zeros(count, steps + 1, 5, dtype=torch.float64)
    observations = torch.zeros(count, steps, OBSERVATION_DIM)
    actions = torch.zeros(count, steps)
    voltages = torch.zeros(count, steps)
    valid = torch.zeros(count, steps + 1, dtype=torch.bool)
    for row, episode in enumerate(episodes):
        length = episode.steps
        states[row, : length + 1] = episode.states.to(torch.float64)
        states[row, length + 1 :] = episode.states[-1].to(torch.float64)
        observations[row, :length] = episode.observations
        actions[row, :length] = episode.actions
        voltages[row, :length] = episode.voltages
        valid[row, : length + 1] = True
    terminated = torch.tensor([episode.terminated for episode in episodes])
    return Trajectories(period, states, observations, actions, voltages, valid, terminated)
