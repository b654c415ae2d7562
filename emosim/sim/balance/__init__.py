"""The balance controller: inverse-dynamics whole-body tracking of a reference with contact forces.

    >>> from emosim.sim import track, TrackConfig
    >>> rollout = track(reference, TrackConfig(mode="balance"))   # walks on its own actuators

Pieces: `BalanceConfig` (gains, weights), `balance_model` (the motor-driven humanoid),
`ControlReference` (the filtered reference and its schedule), the tasks, and
`BalanceController` (one QP per control step).
"""

from emosim.sim.balance.config import PASSIVE_DAMPING, BalanceConfig, parse_balance_settings
from emosim.sim.balance.controller import BalanceController, pyramid_basis
from emosim.sim.balance.model import balance_model, balance_spec, is_balance_model
from emosim.sim.balance.reference import ControlReference

__all__ = [
    "PASSIVE_DAMPING",
    "BalanceConfig",
    "BalanceController",
    "ControlReference",
    "balance_model",
    "balance_spec",
    "is_balance_model",
    "parse_balance_settings",
    "pyramid_basis",
]
