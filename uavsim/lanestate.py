"""The live state of a batch's lanes, in two parts with one concern each (SPEC 4, 8, 10).

:class:`Fleet` is which UAVs each lane has (joined, failed, home cells, start values);
:class:`AllocationState` is what the emergency centre works from and decided (priorities,
PT/PR/EC nodes, regions, relays, the baseline of the dynamicity level). The events of
:mod:`uavsim.events` change them through these methods. Every array is changed in place:
the slot kernels and :class:`uavsim.protocol.BatchView` hold them bound once.
"""

from __future__ import annotations

import numpy as np


class Fleet:
    """The UAVs of each lane, arrays ``(lanes, uavs)``; ``energy`` and ``alive`` are the stacks' rows."""

    def __init__(self, lanes: int, uavs: int, count: int, cells, energy0, energy, alive) -> None:
        # UAVs that join later have their columns from the start, inactive until they join.
        self.joined = np.zeros((lanes, uavs), dtype=bool)
        self.joined[:, :count] = True
        self.failed = np.zeros((lanes, uavs), dtype=bool)
        self.initial_energy = np.concatenate([energy0, np.zeros(uavs - count)])
        self.home = np.zeros((lanes, uavs, 2), dtype=np.int64)
        self.home[:, :count] = cells
        self.start_state = np.zeros((lanes, uavs), dtype=np.int64)
        self.start_energy = np.zeros((lanes, uavs))
        self.start_alive = np.zeros((lanes, uavs), dtype=bool)
        self.energy, self.alive = energy, alive

    def live(self, lane: int) -> np.ndarray:
        """The UAVs of ``lane`` that joined and have not failed."""
        return np.flatnonzero(self.joined[lane] & ~self.failed[lane])

    def can_fail(self, lane: int, u: int) -> bool:
        return u >= 0 and self.joined[lane, u] and not self.failed[lane, u]

    def fail(self, lane: int, u: int) -> None:
        """UAV ``u`` of ``lane`` fails for good: dead now and at every later allocation."""
        self.failed[lane, u] = True
        self.alive[lane, u] = False
        self.start_alive[lane, u] = False

    def place(self, lane: int, cells, state, energy, alive) -> None:
        """Where an allocation put the UAVs of ``lane`` (cells, cell states), with what the flight left them."""
        self.home[lane] = cells
        self.start_state[lane] = state
        self.start_energy[lane] = energy
        self.start_alive[lane] = alive & ~self.failed[lane]  # a failed UAV stays dead

    def next_waiting(self, lane: int) -> int:
        """The first UAV column of ``lane`` that has not joined yet."""
        return int(np.flatnonzero(~self.joined[lane])[0])

    def join(self, lane: int, u: int, cell, energy: float) -> None:
        """UAV ``u`` joins ``lane`` at ``cell`` with ``energy`` J; it waits for a task."""
        self.joined[lane, u] = True
        self.home[lane, u] = cell
        self.energy[lane, u] = energy
        self.start_energy[lane, u] = energy


class AllocationState:
    """The emergency centre's inputs and decisions for each lane."""

    def __init__(self, lanes: int, uavs: int, nodes: dict, priority) -> None:
        self.nodes = [{k: v.copy() for k, v in nodes.items()} for _ in range(lanes)]
        self.priority = np.tile(priority, (lanes, 1))
        self.region = np.full((lanes, uavs), -1, dtype=np.int64)
        self.relay = np.full(lanes, -1, dtype=np.int64)
        self.allocations: list = [None] * lanes
        self.allocation_count = np.zeros(lanes, dtype=np.int64)
        self.baseline: list = [None] * lanes  # (priority, nodes) at the last allocation
        self.fleet_changes = np.zeros(lanes, dtype=np.int64)

    def record(self, lane: int, a) -> None:
        """The emergency centre's allocation ``a`` (an :class:`uavsim.emergency_centre.Allocation`) of ``lane``."""
        self.region[lane] = a.region
        self.relay[lane] = a.relay
        self.allocations[lane] = a

    def set_priority(self, lane: int, values) -> None:
        self.priority[lane] = values

    def move_node(self, lane: int, node: str, to: np.ndarray) -> None:
        """PT or PR of ``lane`` moves to ``to``."""
        self.nodes[lane][node] = to

    def relay_region(self, lane: int) -> int:
        """The region the relay of ``lane`` was sent to, -1 without a relay."""
        r = self.relay[lane]
        return int(self.region[lane, r]) if r >= 0 else -1

    def fleet_changed(self, lane: int) -> None:
        """A UAV failed, joined or ran out of energy in ``lane`` (the dynamicity level counts it)."""
        self.fleet_changes[lane] += 1

    def mark_baseline(self, lane: int) -> None:
        """What the dynamicity level is measured against: the world at this allocation."""
        self.baseline[lane] = (self.priority[lane].copy(), {k: v.copy() for k, v in self.nodes[lane].items()})
        self.fleet_changes[lane] = 0
