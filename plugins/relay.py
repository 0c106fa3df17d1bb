"""Relay choice: which UAV serves the primary network (eq:searchprimary)."""

from __future__ import annotations

import numpy as np

from uavsim import Strategy, hookimpl
from uavsim.physics.energy import residual_energy


def max_residual_energy(sit, primary: int) -> int:
    """``argmax_u E(u) - hops(u, primary centre) * Psi_flight`` over live UAVs; ties to the lower index."""
    n = len(sit.energy)
    weight = residual_energy(sit.energy, sit.hops(np.arange(n), [primary])[:, 0], sit.flight_cost)
    return int(np.argmax(np.where(sit.alive, weight, -np.inf)))


def random_relay(sit, primary: int) -> int:
    """A uniformly random live UAV, from the run's allocation stream."""
    return int(sit.rng.choice(np.flatnonzero(sit.alive)))


@hookimpl
def uavsim_strategies():
    return [
        Strategy("relay", "max-residual-energy", lambda p: max_residual_energy,
                 "UAV with the most energy left after flying to the primary region"),
        Strategy("relay", "random", lambda p: random_relay, "uniformly random UAV"),
    ]
