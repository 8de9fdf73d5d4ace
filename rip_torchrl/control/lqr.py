"""Zero-order-hold discretization and the discrete-time LQR (float64)."""

from __future__ import annotations

import torch
from torch import Tensor


def discretize_zoh(a: Tensor, b: Tensor, period: float) -> tuple[Tensor, Tensor]:
    """(Ad, Bd) of x' = A x + B u with u held constant over `period` (s)."""
    n, m = a.shape[0], b.shape[1]
    augmented = torch.zeros(n + m, n + m, dtype=torch.float64)
    augmented[:n, :n] = a
    augmented[:n, n:] = b
    exponential = torch.linalg.matrix_exp(augmented * period)
    return exponential[:n, :n], exponential[:n, n:]


def discrete_lqr(
    ad: Tensor, bd: Tensor, q: Tensor, r: Tensor, tolerance: float = 1e-12, max_iterations: int = 100_000
) -> Tensor:
    """Gain K of u = -K x minimizing sum x'Qx + u'Ru, by iterating the discrete Riccati equation."""
    p = q.clone()
    for _ in range(max_iterations):
        gain = torch.linalg.solve(r + bd.T @ p @ bd, bd.T @ p @ ad)
        p_next = q + ad.T @ p @ (ad - bd @ gain)
        if torch.max(torch.abs(p_next - p)) <= tolerance * torch.max(torch.abs(p_next)):
            return torch.linalg.solve(r + bd.T @ p_next @ bd, bd.T @ p_next @ ad)
        p = p_next
    raise RuntimeError("discrete Riccati iteration did not converge: is (A, B) stabilizable?")
