"""Energy: flight, moves and transmissions (docs/model.md#energy)."""

from __future__ import annotations

import numpy as np


def hops(cells, target) -> np.ndarray:
    """Manhattan distance in cells from ``cells`` ``(..., 2)`` to ``target`` ``(..., 2)``."""
    return np.abs(np.asarray(cells) - np.asarray(target)).sum(axis=-1)


def flight_energy(n_hops, flight_cost: float) -> np.ndarray:
    """Energy of a flight between regions: ``Psi_flight`` per hop."""
    return np.asarray(n_hops, dtype=float) * flight_cost


def residual_energy(energy, n_hops, flight_cost: float) -> np.ndarray:
    """Energy left after flying ``n_hops``: the weight of eq:searchprimary and eq:searchsecondary."""
    return np.asarray(energy, dtype=float) - flight_energy(n_hops, flight_cost)


def consumption_rate(energy_start, energy_75, slots_75: int) -> np.ndarray:
    """Energy consumption rate in J per slot over the first ``floor(0.75 T)`` slots (docs/model.md#metrics)."""
    if slots_75 <= 0:
        return np.zeros_like(np.asarray(energy_start, dtype=float))
    return (np.asarray(energy_start, dtype=float) - np.asarray(energy_75, dtype=float)) / slots_75


def lifetime(transmissions, energy_end, tx_cost: float) -> np.ndarray:
    """Successful transmissions had the UAV kept hovering and sending until empty (docs/model.md#metrics).

    ``transmissions + floor(energy_end / psi_tx)``.
    """
    return np.asarray(transmissions) + np.floor(np.asarray(energy_end, dtype=float) / tx_cost).astype(np.int64)


def consumption_rate_per_lifetime(energy_start, energy_75, lifetime) -> np.ndarray:
    """Energy consumption rate as the paper's text and the authors' code define it: the drop to slot
    ``floor(0.75 T)`` over the lifetime (docs/model.md#metrics); 0 where the lifetime is not positive."""
    life = np.asarray(lifetime, dtype=float)
    drop = np.asarray(energy_start, dtype=float) - np.asarray(energy_75, dtype=float)
    return np.where(life > 0, drop / np.where(life > 0, life, 1.0), 0.0)


def lifetime_energy_minimum(min_slot, energy_min, tx_cost: float) -> np.ndarray:
    """The authors' lifetime (docs/model.md#metrics): ``t_min + int(E_min / psi_tx) - 1``, at least 0.

    ``t_min`` is the first slot (from 0) after which the energy is lowest, ``E_min`` that energy;
    ``int`` truncates towards 0, as their ``astype(int)``.
    """
    steps = np.trunc(np.asarray(energy_min, dtype=float) / tx_cost).astype(np.int64)
    return np.maximum(np.asarray(min_slot, dtype=np.int64) + steps - 1, 0)
