"""Per-episode metrics (SPEC section 9) and the internal plugin that collects them.

Like pytest's own reporters, the collector is a plugin on the public hooks:
it implements ``uavsim_episode_end`` and hands each record to the batch's sink.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import energy as en
from .hookspec import hookimpl

#: The columns every ``episodes.csv`` starts with, in this order.
COLUMNS = (
    "mode", "run", "episode", "uav", "role", "region", "throughput", "reward", "moves",
    "transmissions", "energy_start", "energy_75", "energy_end", "consumption_rate", "lifetime",
)


@dataclass(frozen=True)
class EpisodeRecord:
    """Aggregates of one episode, arrays ``(lanes, uavs)``."""

    runs: np.ndarray  # (lanes,) run index of each lane
    episode: int
    is_relay: np.ndarray
    region: np.ndarray
    throughput: np.ndarray  # sum_t r_i(t)
    reward: np.ndarray  # sum_t reward_i(t)
    moves: np.ndarray  # actions other than Stay that were carried out
    transmissions: np.ndarray  # slots in which the UAV was alive and sent
    energy_start: np.ndarray  # J, post-allocation energy
    energy_75: np.ndarray  # J, after slot floor(0.75 T)
    energy_end: np.ndarray  # J
    consumption_rate: np.ndarray  # J per slot over the first floor(0.75 T) slots
    lifetime: np.ndarray  # transmissions + floor(energy_end / psi_tx)


class EpisodeAccumulator:
    """Running sums of one episode for every UAV of every lane."""

    def __init__(self, lanes: int, uavs: int, steps: int, energy_start: np.ndarray) -> None:
        shape = (lanes, uavs)
        self.throughput = np.zeros(shape)
        self.reward = np.zeros(shape)
        self.moves = np.zeros(shape, dtype=np.int64)
        self.transmissions = np.zeros(shape, dtype=np.int64)
        self.energy_start = energy_start.copy()
        self.slots_75 = int(np.floor(0.75 * steps))
        self.energy_75 = energy_start.copy()  # stays so if floor(0.75 T) == 0

    def add(self, t: int, rate, reward, moved, sent, energy) -> None:
        self.throughput += rate
        self.reward += reward
        self.moves += moved
        self.transmissions += sent
        if t + 1 == self.slots_75:
            self.energy_75 = energy.copy()

    def record(self, runs, episode, is_relay, region, energy_end, tx_cost: float) -> EpisodeRecord:
        return EpisodeRecord(
            runs=np.asarray(runs), episode=episode, is_relay=is_relay.copy(), region=region.copy(),
            throughput=self.throughput, reward=self.reward, moves=self.moves,
            transmissions=self.transmissions, energy_start=self.energy_start,
            energy_75=self.energy_75, energy_end=energy_end.copy(),
            consumption_rate=en.consumption_rate(self.energy_start, self.energy_75, self.slots_75),
            lifetime=en.lifetime(self.transmissions, energy_end, tx_cost),
        )


@hookimpl
def uavsim_episode_end(batch, episode, record):
    batch.sink.add(batch.label, record)
