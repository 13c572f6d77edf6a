"""ghmpc: greenhouse climate simulation and economic MPC of lettuce production."""

__version__ = "0.1.0"
