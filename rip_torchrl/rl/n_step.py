"""n-step transitions for the replay buffer, from TorchRL's `MultiStepTransform`.

The critics' target for a transition becomes
`sum_{k<m} gamma^k r_{t+k} + gamma^m (1 - terminated_{t+m-1}) Q'(s_{t+m}, ...)`, with
`m = min(n, steps to the end of the episode)`; TorchRL's `TD0Estimator` reads the `steps_to_next_obs`
entry the transform writes and discounts by `gamma^m`.
"""

from __future__ import annotations

from tensordict import TensorDictBase
from torchrl.envs.transforms import MultiStepTransform

# Done keys are summed over the window by MultiStepTransform but not moved to the window's last step; this
# copy is (like every other "next" entry), so a termination inside the window stops the bootstrap.
_TERMINATED_AT_NEXT_OBSERVATION = "terminated_at_next_observation"


class NStepTransitions:
    """Turns collector batches `[num_envs, T]`, in time order, into flat n-step transitions.

    Across calls it keeps the last `n_steps` frames of each env (the transform's own memory), so a
    transition whose window crosses a batch boundary comes out one batch later. With `n_steps == 1`
    it only flattens the batch.
    """

    def __init__(self, n_steps: int, gamma: float) -> None:
        self.transform = MultiStepTransform(n_steps, gamma) if n_steps > 1 else None

    @property
    def added_keys(self) -> tuple[str, ...]:
        """Entries the transitions carry beyond a one-step transition: the target's discount exponent."""
        return () if self.transform is None else ("steps_to_next_obs",)

    def __call__(self, batch: TensorDictBase) -> TensorDictBase | None:
        """The transitions that are complete after `batch`, shape `[num_envs * T']` (None before the first)."""
        if self.transform is None:
            return batch.reshape(-1)
        batch = batch.clone(False)
        batch["next", _TERMINATED_AT_NEXT_OBSERVATION] = batch["next", "terminated"].clone()
        transitions = self.transform.inv(batch)
        if transitions is None:
            return None
        transitions["next", "terminated"] = transitions["next"].pop(_TERMINATED_AT_NEXT_OBSERVATION)
        return transitions.reshape(-1)
