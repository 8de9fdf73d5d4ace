"""How much room a balancing policy has: static feedback from the observation, with the armature lag.

The actor maps the observation (theta, phi, dtheta, dphi via sin/cos, and u_prev) to the voltage; the
motor current, which lags the voltage by L/R, is not observed. Near upright that is static output
feedback u_k = K [theta, phi, dtheta, dphi, u_{k-1}] on the ZOH-discretized linearization, a loop of
state [theta, phi, dtheta, dphi, i, u_{k-1}]. This finds the K of least closed-loop spectral radius
(cross-entropy search) and prints how far K may be scaled or perturbed before the loop goes unstable.

Then the robust design: plants drawn like the env's domain randomization (every physical parameter
times 1 + U(-r, r), or the per-parameter ranges of conf/env/sim2real.yaml), each with 0 and 1 step of
action delay (the voltage applied during period k is then u_{k-1}). A second search minimizes the worst
radius over 15 such plants x 2 delays; both K are evaluated on 45 held-out plants x 2 delays.

With `--policy PATH` (rip-eval's path: actor.onnx, a checkpoint, a run dir) the policy's own local
feedback (its finite-difference Jacobian at the upright equilibrium) is evaluated on the same held-out
plants beside the two designed gains: whether a trained balance is locally robust to the parameters and
the delay. `--velocity-filter` adds the env's velocity estimator (finite difference and low-pass) to
every loop.

    python benchmarks/balance_margin.py [plant] [--range 0.2 | --preset sim2real] [--seed 0] [--policy PATH]
        [--velocity-filter]
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

import torch
from tensordict import TensorDict
from torch import Tensor

from rip_torchrl.config import build_dataclass, compose_config
from rip_torchrl.control.lqr import discretize_zoh
from rip_torchrl.envs.factory import make_env
from rip_torchrl.evaluation.policies import infer_policy_kind, load_policy
from rip_torchrl.plant.dynamics import PHYSICAL_KEYS, linearize_upright, physical_vector
from rip_torchrl.plant.params import PlantParams, load_plant
from rip_torchrl.plant.sensors import SensorModel
from rip_torchrl.task.randomization import DomainRandomization

TRAIN_PLANTS, HELD_OUT_PLANTS, DELAYS = 15, 45, (0, 1)


def closed_loop(ad: Tensor, bd: Tensor, gain: Tensor, max_voltage: Tensor | float, delay_steps: int = 0) -> Tensor:
    """Closed-loop matrices [..., N, 6, 6] for plants ad [..., 5, 5], bd [..., 5, 1] and gains [N, 5].

    The gains map (theta, phi, dtheta, dphi, u_prev) to the normalized action u_k; the voltage is
    u * max_voltage (a float or [...]). The loop state is [x_k, u_{k-1}]: with `delay_steps` 0 the
    voltage of period k is u_k, with 1 it is u_{k-1}.
    """
    n = ad.shape[-1]
    feedback = torch.zeros(gain.shape[0], n + 1, dtype=torch.float64)  # u_k as a function of the loop state
    feedback[:, :4] = gain[:, :4]
    feedback[:, n] = gain[:, 4]
    drive = (torch.as_tensor(max_voltage, dtype=torch.float64)[..., None, None] * bd)[..., None, :, :]  # [..., 1, n, 1]
    loop = torch.zeros(*ad.shape[:-2], gain.shape[0], n + 1, n + 1, dtype=torch.float64)
    loop[..., :n, :n] = ad[..., None, :, :]
    if delay_steps == 0:
        loop[..., :n, :] += drive * feedback.unsqueeze(-2)
    elif delay_steps == 1:
        loop[..., :n, n] += drive[..., 0]
    else:
        raise ValueError(f"delay_steps = {delay_steps}: only 0 and 1 are modelled")
    loop[..., n, :] = feedback
    return loop


def spectral_radius(ad: Tensor, bd: Tensor, gain: Tensor, max_voltage: Tensor | float, delay_steps: int = 0) -> Tensor:
    """Closed-loop spectral radius [..., N] (see `closed_loop`); below 1 is stable."""
    return torch.linalg.eigvals(closed_loop(ad, bd, gain, max_voltage, delay_steps)).abs().amax(-1)


def filtered_loop_radius(
    ad: Tensor, bd: Tensor, gain: Tensor, max_voltage: Tensor, delay_steps: int, pole: float, period: float
) -> Tensor:
    """Spectral radius [P] of the loop with the firmware's velocity estimator (`SensorModel`): the gain [5]
    reads v_k = pole v_{k-1} + (1 - pole) (angle_k - angle_{k-1}) / period instead of the true velocities.
    Loop state [x (5), u_{k-1}, theta_{k-1}, phi_{k-1}, v_theta, v_phi]; plants ad [P, 5, 5], bd [P, 5, 1]."""
    n = ad.shape[-1]
    size = n + 5
    u_prev, angle_prev, velocity = n, (n + 1, n + 2), (n + 3, n + 4)
    estimate = torch.zeros(2, size, dtype=torch.float64)  # v_k as rows over the loop state
    for axis in range(2):
        estimate[axis, velocity[axis]] = pole
        estimate[axis, axis] += (1.0 - pole) / period
        estimate[axis, angle_prev[axis]] -= (1.0 - pole) / period
    feedback = gain[0] * torch.eye(size, dtype=torch.float64)[0] + gain[1] * torch.eye(size, dtype=torch.float64)[1]
    feedback = feedback + gain[2] * estimate[0] + gain[3] * estimate[1]
    feedback[u_prev] += gain[4]
    loop = torch.zeros(ad.shape[0], size, size, dtype=torch.float64)
    loop[:, :n, :n] = ad
    drive = max_voltage[:, None] * bd[..., 0]  # [P, n]
    if delay_steps == 0:
        loop[:, :n, :] += drive[:, :, None] * feedback
    else:
        loop[:, :n, u_prev] += drive
    loop[:, u_prev, :] = feedback
    loop[:, angle_prev[0], 0] = 1.0
    loop[:, angle_prev[1], 1] = 1.0
    loop[:, velocity[0], :] = estimate[0]
    loop[:, velocity[1], :] = estimate[1]
    return torch.linalg.eigvals(loop).abs().amax(-1)


def report_filtered(
    label: str, plants: tuple[Tensor, Tensor, Tensor], gain: Tensor, pole: float, period: float
) -> None:
    """`report` with the velocity estimator in the loop."""
    parts = []
    for delay in DELAYS:
        radii = filtered_loop_radius(plants[0], plants[1], gain, plants[2], delay, pole, period)
        parts.append(f"delay {delay}: {(radii < 1).double().mean().item():.0%} stable, worst {radii.max():.4f}, "
                     f"median {radii.median():.4f}")  # fmt: skip
    print(f"  {label}, velocity filter in the loop: " + "; ".join(parts))


def discrete_plant(plant: PlantParams, period: float) -> tuple[Tensor, Tensor]:
    """ZOH (Ad, Bd) of the upright linearization with the dynamic motor, float64."""
    return discretize_zoh(*linearize_upright(plant, quasi_static=False), period)


def perturbed_plants(
    plant: PlantParams, randomization: DomainRandomization, count: int, period: float, generator: torch.Generator
) -> tuple[Tensor, Tensor, Tensor]:
    """(Ad [count, 5, 5], Bd [count, 5, 1], max_voltage [count]) of plants drawn as the env draws them."""
    physical = randomization.sample(physical_vector(plant, torch.float64), torch.Size([count]), generator)
    samples = [plant.replace(**dict(zip(PHYSICAL_KEYS, row.tolist(), strict=True))) for row in physical]
    ad, bd = zip(*(discrete_plant(sample, period) for sample in samples), strict=True)
    return torch.stack(ad), torch.stack(bd), physical[:, PHYSICAL_KEYS.index("motor.max_voltage")]


def worst_radius(plants: tuple[Tensor, Tensor, Tensor], gain: Tensor) -> Tensor:
    """Worst spectral radius [N] over the plants, each with 0 and 1 step of action delay."""
    radii = [spectral_radius(*plants[:2], gain, plants[2], delay).amax(0) for delay in DELAYS]
    return torch.stack(radii).amax(0)


def cross_entropy(
    cost: Callable[[Tensor], Tensor],
    generator: torch.Generator,
    iterations: int = 200,
    population: int = 400,
    elite: int = 40,
) -> Tensor:
    """The gain [5] of least `cost(gains [N, 5]) -> [N]`, by the cross-entropy method."""
    mean = torch.zeros(5, dtype=torch.float64)
    std = torch.tensor([2.0, 10.0, 0.5, 1.0, 1.0], dtype=torch.float64)
    for _ in range(iterations):
        gains = mean + std * torch.randn(population, 5, generator=generator, dtype=torch.float64)
        best = gains[cost(gains).argsort()[:elite]]
        mean, std = best.mean(0), best.std(0) + 1e-4
    return mean


def nominal_analysis(name: str, plant: PlantParams, period: float, seed: int) -> Tensor:
    """Print the nominal-optimal gain and its margins; return it [5]."""
    ad, bd = discrete_plant(plant, period)
    volts = plant.motor.max_voltage
    generator = torch.Generator().manual_seed(seed)
    mean = cross_entropy(lambda gains: spectral_radius(ad, bd, gains, volts), generator)
    best = mean.unsqueeze(0)
    print(f"{name}: L/R = {1e3 * plant.motor.inductance / plant.motor.resistance:.1f} ms")
    gains = [round(value, 3) for value in mean.tolist()]
    print(f"best radius {spectral_radius(ad, bd, best, volts).item():.4f} with gains per theta, phi, dtheta, dphi, "
          f"u_prev = {gains} (phi: {mean[1].item() * volts:.0f} V/rad)")  # fmt: skip
    scales = torch.tensor([0.3, 0.5, 0.7, 1.0, 1.5, 2.0, 3.0], dtype=torch.float64)
    radii = spectral_radius(ad, bd, best * scales.unsqueeze(1), volts)
    scaled = zip(scales.tolist(), radii.tolist(), strict=True)
    print("gain scaled by", ", ".join(f"{scale:.1f}: {radius:.4f}" for scale, radius in scaled))
    for relative in (0.05, 0.1, 0.2, 0.3):
        perturbed = best * (1 + relative * torch.randn(4000, 5, generator=generator, dtype=torch.float64))
        stable = (spectral_radius(ad, bd, perturbed, volts) < 1).double().mean().item()
        print(f"random relative error {relative:.2f} per gain: {stable:.1%} of the loops stable")
    return mean


def describe(randomization: DomainRandomization) -> str:
    """The ranges in words: one for all parameters, or the nonzero ones by key."""
    values = randomization.ranges.tolist()
    if len(set(values)) == 1:
        return f"+-{values[0]:.0%} on every parameter"
    return ", ".join(f"{key} +-{value:.0%}" for key, value in zip(PHYSICAL_KEYS, values, strict=True) if value)


def report(label: str, plants: tuple[Tensor, Tensor, Tensor], gain: Tensor) -> None:
    """Print, per delay and over both, the stable fraction, worst and median radius of one gain [5]."""
    per_delay = torch.stack([spectral_radius(*plants[:2], gain.unsqueeze(0), plants[2], d)[:, 0] for d in DELAYS])
    parts = []
    for title, radii in (("delay 0", per_delay[0]), ("delay 1", per_delay[1]), ("both", per_delay.flatten())):
        stable = (radii < 1).double().mean().item()
        parts.append(f"{title}: {stable:.0%} stable, worst {radii.max():.4f}, median {radii.median():.4f}")
    print(f"  {label}: " + "; ".join(parts))


# Where each of the gain's inputs (theta, phi, dtheta, dphi, u_prev) sits in the observation: at upright
# d sin(x)/dx = 1 and d cos(x)/dx = 0, so the angles enter through their sines alone.
GAIN_OBSERVATION_INDEX = (0, 3, 2, 5, 6)
UPRIGHT_OBSERVATION = (0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0)


def policy_gain(path: Path, step: float = 1e-3) -> Tensor:
    """The local feedback [5] at upright of any policy rip-eval loads (a checkpoint or run dir, .onnx, int8,
    .c): central differences of its action per observation input."""
    env = make_env(compose_config(), batch_size=[2], seed=0)
    policy = load_policy(infer_policy_kind(path), path, env)
    gain = []
    for index in GAIN_OBSERVATION_INDEX:
        probe = torch.tensor(UPRIGHT_OBSERVATION, dtype=torch.float32).repeat(2, 1)
        probe[0, index] += step
        probe[1, index] -= step
        action = policy(TensorDict({"observation": probe}, batch_size=[2])).reshape(-1).double()
        gain.append((action[0] - action[1]).item() / (2 * step))
    return torch.tensor(gain, dtype=torch.float64)


def robust_analysis(
    plant: PlantParams,
    randomization: DomainRandomization,
    period: float,
    seed: int,
    nominal: Tensor,
    policies: dict[str, Tensor],
    filter_pole: float | None = None,
) -> None:
    """Search K for the worst radius over training plants; compare it with `nominal` on held-out plants."""
    sampler = torch.Generator().manual_seed(seed)
    train = perturbed_plants(plant, randomization, TRAIN_PLANTS, period, sampler)
    held_out = perturbed_plants(plant, randomization, HELD_OUT_PLANTS, period, sampler)
    robust = cross_entropy(lambda gains: worst_radius(train, gains), torch.Generator().manual_seed(seed + 1))
    print(f"robust design: {TRAIN_PLANTS} plants ({describe(randomization)}) x delay {DELAYS}")
    gains = [round(value, 3) for value in robust.tolist()]
    print(f"  worst training radius {worst_radius(train, robust.unsqueeze(0)).item():.4f} with gains {gains} "
          f"(phi: {robust[1].item() * plant.motor.max_voltage:.0f} V/rad nominal)")  # fmt: skip
    print(f"held-out: {HELD_OUT_PLANTS} plants x delay {DELAYS}")
    report("robust K ", held_out, robust)
    report("nominal K", held_out, nominal)
    if filter_pole is not None:
        report_filtered("robust K ", held_out, robust, filter_pole, period)
        report_filtered("nominal K", held_out, nominal, filter_pole, period)
    for label, gain in policies.items():
        gains = [round(value, 3) for value in gain.tolist()]
        print(f"  {label}: local gain {gains} (phi: {gain[1].item() * plant.motor.max_voltage:.0f} V/rad)")
        ad, bd = discrete_plant(plant, period)
        nominal_plant = (ad.unsqueeze(0), bd.unsqueeze(0), torch.tensor([plant.motor.max_voltage], dtype=torch.float64))
        report(f"{label} (nominal plant)", nominal_plant, gain)
        report(label, held_out, gain)
        if filter_pole is not None:
            report_filtered(label, held_out, gain, filter_pole, period)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("plant", nargs="?", default="seed_rip")
    spread = parser.add_mutually_exclusive_group()
    spread.add_argument("--range", type=float, default=0.2, help="relative range r on every physical parameter")
    spread.add_argument("--preset", choices=["sim2real"], help="the per-parameter ranges of conf/env/<preset>.yaml")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--policy", type=Path, action="append", default=[], help="a policy file or run dir (as rip-eval's path)"
    )
    parser.add_argument(
        "--velocity-filter",
        action="store_true",
        help="also with the env's velocity estimator (sensors.velocity_cutoff_hz)",
    )
    args = parser.parse_args()
    plant = load_plant(args.plant)
    if args.preset:
        env = compose_config([f"env={args.preset}"]).env
        randomization = build_dataclass(DomainRandomization, env.randomization, "env.randomization")
    else:
        env = compose_config().env
        randomization = DomainRandomization(relative_range=args.range)
    period = env.period  # Ts (s) of the training env (conf/env/*.yaml)
    nominal = nominal_analysis(args.plant, plant, period, args.seed)
    policies = {str(path): policy_gain(path) for path in args.policy}
    pole = build_dataclass(SensorModel, env.sensors, "env.sensors").filter_coefficient(period)
    robust_analysis(plant, randomization, period, args.seed, nominal, policies, pole if args.velocity_filter else None)


if __name__ == "__main__":
    main()
