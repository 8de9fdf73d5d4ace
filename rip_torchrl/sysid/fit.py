"""The windowed prediction-error fit and what the data can identify.

Every window of W steps is simulated from its own initial state (multiple shooting: the angles tied
to the measured ones, the velocities and the current free), with the plant's free log-scales shared
by all windows. The residuals are the predicted minus the measured angles in units of the encoder's
quantization noise (one count / sqrt(12)), plus a weak prior pulling each log-scale to 0. The fit
is Levenberg-Marquardt on the Jacobian through the simulator (central differences by default, or
forward-mode autograd: `_Problem.jacobian`).

The measured angles are the encoder counts, and the voltages are what the firmware commanded, so the
velocity filter of the firmware does not enter this fit: it only shaped which voltages were sent.

Identifiability: the posterior covariance of the log-scales (the inverse Gauss-Newton Hessian,
nuisance states marginalized) gives each parameter a relative standard deviation. A parameter whose
deviation exceeds `max_relative_std` is not identified by the data; the directions the data leave
undetermined (eigenvectors of the data's information about the parameters) show which parameters the
data fix only in combination. Such parameters keep their prior value, one at a time in `fix_order`,
and the fit is repeated until every parameter left free is identified.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor
from torch.autograd import forward_ad

from rip_torchrl.sysid.data import SysidError, Windows
from rip_torchrl.sysid.model import PlantModel


@dataclass(frozen=True)
class FitSettings:
    prior_std: float = 1.0  # std of each log-scale's prior (1 = a factor e)
    max_relative_std: float = 0.03  # a parameter is identified when its relative std is at most this
    max_iterations: int = 50  # Levenberg-Marquardt iterations per fit
    fix_order: tuple[str, ...] = ()  # which parameter of an unidentified group keeps its prior first
    jacobian: str = "finite_difference"  # or "autograd" (`_Problem.jacobian`)

    def __post_init__(self) -> None:
        if not (self.prior_std > 0 and math.isfinite(self.prior_std)):
            raise SysidError(f"prior_std = {self.prior_std}: must be > 0")
        if not self.max_relative_std > 0:
            raise SysidError(f"max_relative_std = {self.max_relative_std}: must be > 0")
        if self.max_iterations < 1:
            raise SysidError(f"max_iterations = {self.max_iterations}: must be >= 1")
        if self.jacobian not in ("finite_difference", "autograd"):
            raise SysidError(f"jacobian = {self.jacobian!r}: expected 'finite_difference' or 'autograd'")


@dataclass(frozen=True)
class Direction:
    """A combination of log-scales the data leave undetermined: moving the parameters by `weights`
    (normalized, largest 1) changes the prediction by less than `relative_std` allows."""

    weights: dict[str, float]
    relative_std: float


@dataclass(frozen=True)
class FitResult:
    log_scale: Tensor  # [len(model.free)], 0 where a parameter kept its prior
    identified: tuple[str, ...]
    kept_prior: tuple[str, ...]
    relative_std: dict[str, float]  # of the identified parameters, from the final fit
    undetermined: tuple[Direction, ...]  # from the fit with every parameter free
    rms_counts: float  # fit residual RMS in encoder counts
    iterations: int


def _first_states(model: PlantModel, windows: Windows, period: float) -> Tensor:
    """Initial states [N, state_dim] to start from: measured angles, velocities from a line through the
    first 5 samples, the quasi-static current of the prior motor."""
    angles = windows.angles
    samples = min(5, angles.shape[1])
    time = torch.arange(samples, dtype=torch.float64) * period
    time = time - time.mean()
    slope = ((angles[:, :samples] - angles[:, :samples].mean(1, keepdim=True)) * time[:, None]).sum(1) / (time**2).sum()
    state = torch.cat((angles[:, 0], slope), dim=-1)
    if model.state_dim == 5:
        motor = model.prior.motor
        current = (windows.voltages[:, :1] - motor.back_emf_constant * slope[:, :1]) / motor.resistance
        state = torch.cat((state, current), dim=-1)
    return state


class _Problem:
    """Residuals of the active log-scales and the window states, stacked in one vector z."""

    def __init__(self, model: PlantModel, windows: Windows, resolution: float, prior_std: float,
                 active: Sequence[int], fixed_log_scale: Tensor | None = None,
                 jacobian: str = "finite_difference") -> None:  # fmt: skip
        self.jacobian_method = jacobian
        self.model, self.windows = model, windows
        # the log-scales of the parameters outside `active` (0: their prior)
        self.fixed = torch.zeros(len(model.free), dtype=torch.float64) if fixed_log_scale is None else fixed_log_scale
        self.noise = resolution / math.sqrt(12.0)
        self.prior_std = prior_std
        self.active = list(active)
        self.embed = torch.zeros(len(model.free), len(self.active), dtype=torch.float64)
        for column, index in enumerate(self.active):
            self.embed[index, column] = 1.0

    def split(self, z: Tensor) -> tuple[Tensor, Tensor]:
        n = len(self.active)
        return self.fixed + self.embed @ z[:n], z[n:].reshape(len(self.windows), self.model.state_dim)

    def residuals(self, z: Tensor) -> Tensor:
        log_scale, states = self.split(z)
        data, start = self._window_residuals(log_scale, states)
        return torch.cat((data.reshape(-1), start.reshape(-1), z[: len(self.active)] / self.prior_std))

    def _window_residuals(self, log_scale: Tensor, states: Tensor) -> tuple[Tensor, Tensor]:
        predicted = self.model.predict(log_scale, states, self.windows.voltages)
        data = (predicted - self.windows.angles[:, 1:]) / self.noise
        start = (states[..., :2] - self.windows.angles[:, 0]) / self.noise
        return data, start

    def jacobian(self, z: Tensor) -> Tensor:
        """d residuals / dz. A window's residuals depend on its own state only, so one tangent per state
        component serves every window at once: len(active) + state_dim directions in all, evaluated in one
        batched simulator call that carries a copy of the problem per direction. `finite_difference`
        (central, step 1e-6) is ~15x faster on this CPU than `autograd` (forward mode), which it matches
        to ~1e-7 (tests/sysid)."""
        method = self.jacobian_method
        n, (windows, d) = len(self.active), (len(self.windows), self.model.state_dim)
        directions = n + d
        active_scale, states = z[:n], z[n:].reshape(windows, d)
        tangents_scale = torch.cat((torch.eye(n, dtype=z.dtype), torch.zeros(d, n, dtype=z.dtype)))
        tangents_state = torch.cat((torch.zeros(n, d, dtype=z.dtype), torch.eye(d, dtype=z.dtype)))
        tangents_state = tangents_state[:, None, :].expand(-1, windows, -1)
        if method == "autograd":
            with forward_ad.dual_level():
                scale = forward_ad.make_dual(active_scale.expand(directions, n).contiguous(), tangents_scale)
                state = forward_ad.make_dual(states.expand(directions, windows, d).contiguous(),
                                             tangents_state.contiguous())  # fmt: skip
                data, _ = self._window_residuals(self.fixed + scale @ self.embed.T, state)
                derivatives = forward_ad.unpack_dual(data).tangent  # [directions, windows, W, 2]
        else:  # finite_difference (FitSettings admits no other)
            step = 1e-6
            scale = active_scale + step * torch.cat((tangents_scale, -tangents_scale))
            state = states + step * torch.cat((tangents_state, -tangents_state))
            data, _ = self._window_residuals(self.fixed + scale @ self.embed.T, state)
            derivatives = (data[:directions] - data[directions:]) / (2.0 * step)
        rows = derivatives.shape[2] * 2
        by_scale = derivatives[:n].reshape(n, windows * rows).T
        own = derivatives[n:].permute(1, 2, 3, 0).reshape(windows, rows, d)  # window i's rows vs its state
        by_state = torch.zeros(windows, rows, windows, d, dtype=z.dtype)
        index = torch.arange(windows)
        by_state[index, :, index, :] = own
        data = torch.cat((by_scale, by_state.reshape(windows * rows, windows * d)), dim=1)
        start = torch.zeros(windows, 2, n + windows * d, dtype=z.dtype)
        for component in range(2):
            start[index, component, n + index * d + component] = 1.0 / self.noise
        prior = torch.cat((torch.eye(n, dtype=z.dtype) / self.prior_std, torch.zeros(n, windows * d, dtype=z.dtype)), 1)
        return torch.cat((data, start.reshape(windows * 2, -1), prior))

    @property
    def data_size(self) -> int:
        return self.windows.angles[:, 1:].numel()


def _levenberg_marquardt(problem: _Problem, z: Tensor, iterations: int) -> tuple[Tensor, Tensor, Tensor, int]:
    """(z, residuals, Jacobian at z, iterations used)."""
    r = problem.residuals(z)
    cost = float(r @ r)
    damping = 1e-3
    jacobian = problem.jacobian(z)
    used = 0
    for _ in range(iterations):
        gradient = jacobian.T @ r
        hessian = jacobian.T @ jacobian
        scale = torch.diag(hessian).clamp_min(1e-12)
        improved = False
        while damping < 1e12:
            step = torch.linalg.solve(hessian + damping * torch.diag(scale), -gradient)
            candidate = z + step
            r_new = problem.residuals(candidate)
            cost_new = float(r_new @ r_new)
            if math.isfinite(cost_new) and cost_new < cost:
                improved = True
                break
            damping *= 4.0
        if not improved:
            break
        used += 1
        relative_decrease = (cost - cost_new) / max(cost, 1e-300)
        z, r, cost = candidate, r_new, cost_new
        damping = max(damping / 3.0, 1e-9)
        jacobian = problem.jacobian(z)
        if relative_decrease < 1e-10:
            break
    return z, r, jacobian, used


def _parameter_covariance(problem: _Problem, r: Tensor, jacobian: Tensor) -> tuple[Tensor, Tensor]:
    """(posterior covariance of the active log-scales with the prior, the data's information about them
    alone), both with the window states marginalized and scaled by the residual variance when above 1."""
    n = len(problem.active)
    m = problem.data_size + 2 * len(problem.windows)
    data_r, data_j = r[:m], jacobian[:m]
    variance = max(1.0, float(data_r @ data_r) / max(m - jacobian.shape[1], 1))
    information = data_j.T @ data_j
    prior = torch.zeros_like(information)
    prior[:n, :n] = torch.eye(n, dtype=torch.float64) / problem.prior_std**2
    posterior = torch.linalg.inv(information / variance + prior)[:n, :n]
    # Schur complement: what the data say about the parameters once the states are free.
    states = information[n:, n:] + 1e-9 * torch.eye(information.shape[0] - n, dtype=torch.float64)
    data_only = information[:n, :n] - information[:n, n:] @ torch.linalg.solve(states, information[n:, :n])
    return posterior, data_only / variance


def _undetermined(free: Sequence[str], data_information: Tensor, max_std: float) -> tuple[Direction, ...]:
    eigenvalues, vectors = torch.linalg.eigh(0.5 * (data_information + data_information.T))
    directions = []
    for value, vector in zip(eigenvalues.tolist(), vectors.T, strict=True):
        std = 1.0 / math.sqrt(value) if value > 0 else math.inf
        if std > max_std:
            vector = vector / vector.abs().max()
            vector = vector * torch.sign(vector[vector.abs().argmax()])
            weights = {key: round(float(w), 2) for key, w in zip(free, vector, strict=True) if abs(float(w)) >= 0.05}
            directions.append(Direction(weights, std))
    return tuple(directions)


def fit(model: PlantModel, windows: Windows, resolution: float, period: float, settings: FitSettings) -> FitResult:
    """Fit the free parameters of `model` to `windows`; keep the unidentified ones at their prior."""
    if len(windows) < 2:
        raise SysidError(f"{len(windows)} window(s) of {windows.steps} steps to fit: record longer (the fit needs "
                         f"at least {2 * windows.steps * period:g} s outside the held-out part)")  # fmt: skip
    active = list(range(len(model.free)))
    log_scale = torch.zeros(len(model.free), dtype=torch.float64)
    states = _first_states(model, windows, period)
    undetermined: tuple[Direction, ...] | None = None
    total_iterations = 0
    while True:
        problem = _Problem(model, windows, resolution, settings.prior_std, active, jacobian=settings.jacobian)
        z = torch.cat((log_scale[active], states.reshape(-1)))
        z, r, jacobian, used = _levenberg_marquardt(problem, z, settings.max_iterations)
        total_iterations += used
        log_scale, states = problem.split(z)
        posterior, data_information = _parameter_covariance(problem, r, jacobian)
        std = {model.free[index]: math.sqrt(float(posterior[column, column])) for column, index in enumerate(active)}
        if undetermined is None:
            undetermined = _undetermined(model.free, data_information, settings.max_relative_std)
        unidentified = [key for key, value in std.items() if value > settings.max_relative_std]
        if not unidentified:
            break
        ranked = [key for key in settings.fix_order if key in unidentified] or sorted(unidentified, key=std.get)[::-1]
        fixed = model.free.index(ranked[0])
        active.remove(fixed)
        log_scale = log_scale.clone()
        log_scale[fixed] = 0.0
        if not active:
            break
    rms = float(r[: problem.data_size].pow(2).mean().sqrt()) / math.sqrt(12.0)
    kept = tuple(key for index, key in enumerate(model.free) if index not in active)
    return FitResult(
        log_scale=log_scale.detach(),
        identified=tuple(model.free[index] for index in active),
        kept_prior=kept,
        relative_std={key: value for key, value in std.items() if key not in kept},  # the last fixed one out
        undetermined=undetermined,
        rms_counts=rms,
        iterations=total_iterations,
    )


def estimate_states(model: PlantModel, log_scale: Tensor, windows: Windows, resolution: float, period: float,
                    iterations: int = 20) -> Tensor:  # fmt: skip
    """Initial states [N, state_dim] of `windows` with the parameters fixed (for an open-loop prediction
    from the first few measured steps)."""
    problem = _Problem(model, windows, resolution, 1.0, [], fixed_log_scale=log_scale.detach())
    z, _, _, _ = _levenberg_marquardt(problem, _first_states(model, windows, period).reshape(-1), iterations)
    return z.reshape(len(windows), model.state_dim)


SIGN_CHECK_STEPS = 10  # measured steps each window's initial state is estimated from


def pendulum_sign_errors(model: PlantModel, windows: Windows, resolution: float, period: float) -> tuple[float, float]:
    """RMS open-loop error (rad) of the prior model's pendulum-angle prediction over `windows`, for the
    pendulum angles as recorded and mirrored (phi -> 2 pi - phi: the encoder counting the other way).

    An encoder wired the other way round makes the pendulum swing against the arm in the data, which no
    plant parameters can fit: the mirrored data then predicts several times better (tests/sysid)."""
    prior = torch.zeros(len(model.free), dtype=torch.float64)
    errors = []
    for pendulum in (windows.angles[..., 1], 2.0 * math.pi - windows.angles[..., 1]):
        angles = torch.stack((windows.angles[..., 0], pendulum), dim=-1)
        head = Windows(angles[:, : SIGN_CHECK_STEPS + 1].contiguous(), windows.voltages[:, :SIGN_CHECK_STEPS])
        start = estimate_states(model, prior, head, resolution, period)
        with torch.no_grad():
            predicted = model.predict(prior, start, windows.voltages)
        errors.append(float((predicted[..., 1] - angles[:, 1:, 1]).pow(2).mean().sqrt()))
    return errors[0], errors[1]
