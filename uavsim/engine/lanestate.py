"""The live state of a batch's lanes, in three parts with one concern each
(docs/model.md#energy, #emergency-centre, #time, #dynamics, #authors-code).

:class:`SlotState` is the per-UAV arrays the slot kernels change (energies, rates, cells,
liveness, the episode's sums), packed as :data:`uavsim.engine.slotkernels.LAYOUT` declares them;
:class:`Fleet` is which UAVs each lane has (joined, failed, home cells, start values);
:class:`AllocationState` is what the emergency centre works from and decided (priorities,
PT/PR/EC nodes, regions, relays, the baseline of the dynamicity level). The events of
:mod:`uavsim.engine.events` change them through these methods. Every array is changed in place:
the slot kernels and :class:`uavsim.plugin.protocol.BatchView` hold them bound once.
"""

from __future__ import annotations

import numpy as np

from uavsim.engine import slotkernels
from uavsim.physics.channel import distance


class SlotState:
    """The per-UAV arrays ``(lanes, uavs)`` of the slots, and whether each lane's relay serves.

    ``F``, ``B`` and ``I`` are the float, bool and int stacks the compiled kernels take; each
    row is also an attribute named as :data:`uavsim.engine.slotkernels.LAYOUT` names it
    (``slots.rate is`` a view of ``slots.F[RATE]``), so the layout is declared in one place.
    ``spectrum`` (bool ``(lanes,)``): whether the lane's relay serves in the current slot.
    """

    def __init__(self, lanes: int, uavs: int) -> None:
        self.stacks = slotkernels.stacks(lanes, uavs)
        self.F, self.B, self.I = (self.stacks[s] for s in ("F", "B", "I"))
        self.rows = slotkernels.named_views(self.stacks)
        clash = set(self.rows) & set(dir(type(self)))
        if clash:  # a LAYOUT row would hide a method
            raise ValueError(f"LAYOUT rows {sorted(clash)} clash with SlotState's methods")
        vars(self).update(self.rows)  # energy, rate, prev_rate, ..., state, before, action, moves, ...
        self.spectrum = np.zeros(lanes, dtype=bool)

    def reset(self, fleet: "Fleet") -> None:
        """Every UAV back to its post-allocation cell and energy (docs/model.md#runs), episode sums to 0.

        A UAV that failed stays failed.
        """
        self.state[:] = fleet.start_state
        self.energy[:] = fleet.start_energy
        self.alive[:] = fleet.start_alive & ~fleet.failed
        slotkernels.clear_episode(self.stacks)

    def place(self, lane: int, fleet: "Fleet", flight) -> None:
        """The UAVs of ``lane`` where the allocation put them, with what the flight left them, ``flight`` slots away."""
        self.state[lane] = fleet.start_state[lane]
        self.energy[lane] = fleet.start_energy[lane]
        self.alive[lane] = fleet.start_alive[lane]
        self.flight[lane] = flight

    def start_rates(self, maps: np.ndarray) -> None:
        """``r(t-1)`` of an episode's first slot: the rate at each UAV's start cell (docs/model.md#learning)."""
        self.prev_rate[:] = slotkernels.start_rates(maps, self.state)

    def forget_transition(self, lane: int, maps: np.ndarray) -> None:
        """What the UAVs of ``lane`` did before a re-allocation is no transition to learn from in their new regions."""
        self.was_alive[lane] = False
        self.moved[lane] = False
        self.prev_rate[lane] = slotkernels.start_rates(maps[lane:lane + 1], self.state[lane:lane + 1])[0]

    def just_died(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lanes, uavs)`` of the UAVs that died in the last kernel call (the ``died`` row)."""
        return np.nonzero(self.died)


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
        # energy_start of the episode's record: start_energy as the episode's first slot found it. A
        # re-allocation during the episode moves start_energy (where the next episodes start) but not this,
        # so the flight it costs counts in this episode's consumption (docs/model.md#metrics).
        self.episode_energy = np.zeros((lanes, uavs))
        self.start_alive = np.zeros((lanes, uavs), dtype=bool)
        self.energy, self.alive = energy, alive

    def live(self, lane: int) -> np.ndarray:
        """The UAVs of ``lane`` that joined and have not failed."""
        return np.flatnonzero(self.joined[lane] & ~self.failed[lane])

    def candidates(self, lane: int, region: np.ndarray) -> np.ndarray:
        """UAVs of ``lane`` that can take a task: joined, not failed, alive or waiting for a task (``region`` -1)."""
        return self.joined[lane] & ~self.failed[lane] & (self.alive[lane] | (region < 0)) & (self.energy[lane] > 0)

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

    def begin_episode(self) -> None:
        """The energies the episode starts with, once the allocation at its start (if any) is made."""
        self.episode_energy[:] = self.start_energy

    def next_waiting(self, lane: int) -> int:
        """The first UAV column of ``lane`` that has not joined yet."""
        return int(np.flatnonzero(~self.joined[lane])[0])

    def join(self, lane: int, u: int, cell, energy: float) -> None:
        """UAV ``u`` joins ``lane`` at ``cell`` with ``energy`` J; it waits for a task."""
        self.joined[lane, u] = True
        self.home[lane, u] = cell
        self.energy[lane, u] = energy
        self.start_energy[lane, u] = energy
        self.episode_energy[lane, u] = energy  # a joiner's episode starts when it joins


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
        """The emergency centre's allocation ``a`` (an :class:`uavsim.engine.emergency_centre.Allocation`) of ``lane``."""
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

    def dynamicity(self, lane: int, weights: dict, grid) -> float:
        """The dynamicity level of ``lane`` since its last allocation (docs/model.md#dynamics,
        :mod:`uavsim.engine.events`).

        ``weights``: the scenario's ``[dynamics]`` table (``w_priority``, ``w_displacement``, ``w_fleet``).
        """
        then_priority, then_nodes = self.baseline[lane]
        moved = sum(float(distance(self.nodes[lane][k], then_nodes[k])) for k in ("pt", "pr"))
        allocated = max(1, int((self.allocations[lane].region >= 0).sum()))
        return float(weights.w_priority * total_variation(self.priority[lane], then_priority)
                     + weights.w_displacement * moved / float(np.hypot(*grid))
                     + weights.w_fleet * int(self.fleet_changes[lane]) / allocated)

    def mark_baseline(self, lane: int) -> None:
        """What the dynamicity level is measured against: the world at this allocation."""
        self.baseline[lane] = (self.priority[lane].copy(), {k: v.copy() for k, v in self.nodes[lane].items()})
        self.fleet_changes[lane] = 0


def total_variation(p, q) -> float:
    """Total-variation distance between two non-negative maps, each normalised to sum 1."""
    p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
    ps, qs = p.sum(), q.sum()
    p = p / ps if ps > 0 else np.full_like(p, 1.0 / len(p))
    q = q / qs if qs > 0 else np.full_like(q, 1.0 / len(q))
    return 0.5 * float(np.abs(p - q).sum())
