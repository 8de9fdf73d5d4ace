"""How much room a balancing policy has: static feedback from the observation, with the armature lag.

The actor maps the observation (theta, phi, dtheta, dphi via sin/cos, and u_prev) to the voltage; the
motor current, which lags the voltage by L/R, is not observed. Near upright that is static output
feedback u_k = K [theta, phi, dtheta, dphi, u_{k-1}] on the ZOH-discretized linearization, a loop of
state [theta, phi, dtheta, dphi, i, u_{k-1}]. This finds the K of least closed-loop spectral radius
(cross-entropy search) and prints how far K may be scaled or perturbed before the loop goes unstable.

    python benchmarks/balance_margin.py [plant]      # default seed_rip
"""

from __future__ import annotations

import argparse

import torch

from rip_torchrl.config import compose_config
from rip_torchrl.control.lqr import discretize_zoh
from rip_torchrl.plant.dynamics import linearize_upright
from rip_torchrl.plant.params import load_plant


def closed_loop(ad: torch.Tensor, bd: torch.Tensor, gain: torch.Tensor, max_voltage: float) -> torch.Tensor:
    """The closed-loop matrix for gains [N, 5] (normalized action per theta, phi, dtheta, dphi, u_prev)."""
    n = ad.shape[0]
    feedback = torch.zeros(gain.shape[0], n + 1, dtype=torch.float64)  # u_k as a function of the loop state
    feedback[:, :4] = gain[:, :4]
    feedback[:, n] = gain[:, 4]
    loop = torch.zeros(gain.shape[0], n + 1, n + 1, dtype=torch.float64)
    loop[:, :n, :n] = ad
    loop[:, :n, :] += max_voltage * bd[:, 0].view(1, n, 1) * feedback.unsqueeze(1)
    loop[:, n, :] = feedback
    return loop


def spectral_radius(ad, bd, gain, max_voltage) -> torch.Tensor:
    return torch.linalg.eigvals(closed_loop(ad, bd, gain, max_voltage)).abs().amax(-1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("plant", nargs="?", default="seed_rip")
    args = parser.parse_args()
    plant = load_plant(args.plant)
    period = compose_config().env.period  # Ts (s) of the training env (conf/env/default.yaml)
    ad, bd = discretize_zoh(*linearize_upright(plant, quasi_static=False), period)
    volts = plant.motor.max_voltage
    generator = torch.Generator().manual_seed(0)
    mean = torch.zeros(5, dtype=torch.float64)
    std = torch.tensor([2.0, 10.0, 0.5, 1.0, 1.0], dtype=torch.float64)
    for _ in range(200):
        gains = mean + std * torch.randn(400, 5, generator=generator, dtype=torch.float64)
        elite = gains[spectral_radius(ad, bd, gains, volts).argsort()[:40]]
        mean, std = elite.mean(0), elite.std(0) + 1e-4
    best = mean.unsqueeze(0)
    print(f"{args.plant}: L/R = {1e3 * plant.motor.inductance / plant.motor.resistance:.1f} ms")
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


if __name__ == "__main__":
    main()
