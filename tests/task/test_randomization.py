"""Per-episode domain randomization (`task/randomization.py`): the ranges, and the edge-weighted law."""

import math

import pytest
import torch

from rip_torchrl.plant.dynamics import PHYSICAL_KEYS
from rip_torchrl.task.randomization import DomainRandomization

NOMINAL = torch.arange(1, len(PHYSICAL_KEYS) + 1, dtype=torch.float64)


def _relative_offsets(randomization: DomainRandomization, draws: int = 200_000) -> torch.Tensor:
    generator = torch.Generator().manual_seed(0)
    return randomization.sample(NOMINAL, torch.Size([draws]), generator) / NOMINAL - 1.0


def test_every_parameter_stays_within_its_range_and_per_parameter_overrides_it():
    offsets = _relative_offsets(DomainRandomization(relative_range=0.2, per_parameter={"pendulum.damping": 0.8}))
    damping = PHYSICAL_KEYS.index("pendulum.damping")
    limits = torch.full((len(PHYSICAL_KEYS),), 0.2, dtype=torch.float64)
    limits[damping] = 0.8
    assert torch.all(offsets.abs() <= limits)
    assert torch.allclose(offsets.abs().amax(0), limits, rtol=1e-3)


def test_the_edge_weighted_law_puts_a_third_of_the_draws_in_each_outer_quarter_of_the_same_range():
    uniform = _relative_offsets(DomainRandomization(relative_range=0.2))
    edges = _relative_offsets(DomainRandomization(relative_range=0.2, edge_weighted=True))
    assert torch.all(edges.abs() <= 0.2)
    top_quarter = lambda offsets: (offsets > 0.1).double().mean().item()  # noqa: E731
    assert math.isclose(top_quarter(uniform), 0.25, abs_tol=0.005)
    assert math.isclose(top_quarter(edges), 1 / 3, abs_tol=0.005)  # arcsine law: 1 - (2/pi) asin(sqrt(3/4))
    assert math.isclose(edges.mean().item(), 0.0, abs_tol=1e-3), "both laws are centred on the nominal plant"


def test_the_edge_weighted_law_draws_as_many_numbers_as_the_uniform_one():
    """The switch changes the law, not the random stream: what is drawn after the parameters (the initial
    states, the latency) stays the same."""
    states = []
    for edge_weighted in (False, True):
        generator = torch.Generator().manual_seed(3)
        DomainRandomization(relative_range=0.2, edge_weighted=edge_weighted).sample(NOMINAL, torch.Size([8]), generator)
        states.append(torch.rand(4, generator=generator))
    assert torch.equal(*states)


def test_a_log_uniform_factor_spans_decades_evenly_and_replaces_that_keys_relative_range():
    """The seed's 0.2509 H inductance may be a slip for mH: a factor from 0.01 to 1.3 covers both, as many draws
    per decade, where 1 + U(-r, r) cannot go below 1 - r."""
    key = "motor.inductance"
    randomization = DomainRandomization(relative_range=0.2, log_uniform_factor={key: (0.01, 1.3)})
    factor = (_relative_offsets(randomization) + 1.0)[:, PHYSICAL_KEYS.index(key)]
    assert factor.min() >= 0.01 and factor.max() <= 1.3
    assert math.isclose(factor.min().item(), 0.01, rel_tol=1e-3)
    assert math.isclose(factor.max().item(), 1.3, rel_tol=1e-3)
    per_decade = [((factor >= low) & (factor < 10 * low)).double().mean().item() for low in (0.01, 0.1)]
    assert all(math.isclose(share, 1 / math.log10(130), abs_tol=0.005) for share in per_decade)
    others = _relative_offsets(DomainRandomization(relative_range=0.2))
    unchanged = [i for i, name in enumerate(PHYSICAL_KEYS) if name != key]
    assert torch.equal(_relative_offsets(randomization)[:, unchanged], others[:, unchanged]), "the same random stream"


def test_a_log_uniform_factor_that_is_not_positive_low_to_high_is_a_clear_error():
    with pytest.raises(ValueError, match=r"^log_uniform_factor\.motor\.inductance = \[0\.0, 1\.3\]: need 0 < low <= "
                                         r"high$"):  # fmt: skip
        DomainRandomization(log_uniform_factor={"motor.inductance": (0.0, 1.3)})
    with pytest.raises(ValueError, match=r"log_uniform_factor: unknown key 'motor\.inductanse'"):
        DomainRandomization(log_uniform_factor={"motor.inductanse": (0.1, 1.0)})


def test_a_log_uniform_share_keeps_the_rest_of_the_episodes_on_the_keys_relative_range():
    """Half of the episodes on Table I's inductance (+-30 %), half anywhere from 2.5 mH to 0.33 H: a policy
    trained on the log-uniform law alone sees the published 0.25 H in 13 % of its episodes."""
    key = "motor.inductance"
    mixed = DomainRandomization(per_parameter={key: 0.3}, log_uniform_factor={key: (0.01, 1.3)}, log_uniform_share=0.5)
    factor = (_relative_offsets(mixed) + 1.0)[:, PHYSICAL_KEYS.index(key)]
    near = ((factor >= 0.7) & (factor <= 1.3)).double().mean().item()
    assert math.isclose(near, 0.5 + 0.5 * math.log(1.3 / 0.7) / math.log(130), abs_tol=0.005)
    assert math.isclose((factor < 0.1).double().mean().item(), 0.5 / math.log10(130), abs_tol=0.005)
    assert factor.min() >= 0.01 and factor.max() <= 1.3
    with pytest.raises(ValueError, match=r"^log_uniform_share = 0\.0: need 0 < share <= 1$"):
        DomainRandomization(log_uniform_share=0.0)
