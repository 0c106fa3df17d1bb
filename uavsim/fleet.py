"""The UAVs of a batch of lanes, and what happens to them in one slot (SPEC 3, 6).

Every array is ``(lanes, uavs)``. The functions here are the physics of a slot
on those arrays; the SimPy processes in :mod:`uavsim.engine` decide when they
happen.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .topology import STAY


@dataclass(frozen=True)
class MobilitySpec:
    """What a mobility strategy's factory is given."""

    lanes: int
    uavs: int
    region_shape: tuple[int, int]
    available: np.ndarray  # (S, 5) bool: actions that stay inside the region
    next_state: np.ndarray  # (S, 5) int: state reached by each action


@dataclass(frozen=True)
class SlotView:
    """Read-only look at one slot, for ``uavsim_slot_end`` observers."""

    time: float
    slot: int
    state: np.ndarray  # cell state after the slot's move
    action: np.ndarray
    moved: np.ndarray
    sent: np.ndarray
    rate: np.ndarray  # r_i(t), bit/s/Hz
    reward: np.ndarray
    energy: np.ndarray  # J, after the slot
    alive: np.ndarray


def move(state, energy, alive, action, next_state, move_cost: float):
    """Apply the RL actions: a move costs ``Psi_move``; a UAV that cannot pay dies where it is.

    Returns ``(state, energy, alive, moved, died)``.
    """
    wants = alive & (action != STAY)
    can = energy - move_cost >= 0
    moved = wants & can
    died = wants & ~can
    new_state = np.where(moved, next_state[state, action], state)
    return new_state, energy - move_cost * moved, alive & ~died, moved, died


def can_send(energy, alive, tx_cost: float):
    """Which UAVs can pay for this slot's transmission (``psi_tx``)."""
    return alive & (energy - tx_cost >= 0)


def slot_rates(ratemap, state, sent) -> np.ndarray:
    """Each UAV's rate ``r_i(t)``: its map ``(lanes, uavs, S)`` at its cell, 0 if it did not send."""
    r = np.take_along_axis(ratemap, state[..., None], axis=2)[..., 0]
    return np.where(sent, r, 0.0)


def sensing_senders(alive_energy_ok, is_relay, spectrum):
    """Sensing UAVs send only when the primary network granted spectrum this slot.

    ``spectrum`` ``(lanes, 1)`` is false where the relay did not serve: the
    primary network then grants no spectrum and every sensing rate is 0 (SPEC 2).
    """
    return alive_energy_ok & ~is_relay & spectrum
