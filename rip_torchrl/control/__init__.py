"""Classical controllers: LQR about upright and energy-based swing-up."""

from rip_torchrl.control.baseline import EnergySwingUpLQR
from rip_torchrl.control.lqr import discrete_lqr, discretize_zoh

__all__ = ["EnergySwingUpLQR", "discrete_lqr", "discretize_zoh"]
