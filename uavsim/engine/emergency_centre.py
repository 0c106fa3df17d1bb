"""The emergency centre: task and region allocation (docs/model.md#emergency-centre, Algorithm 1).

The order is fixed by the model; every decision in it is a strategy:

1. the primary region (``primary_region``),
2. the relay UAV (``relay``), which flies to the primary region's centre,
3. the sensing regions (``sensing_regions``), ``N - 1`` of them,
4. the assignment of the other UAVs to them (``sensing_allocation``), with
   weights ``E_i - hops_i(r) * Psi_flight`` (eq:searchsecondary),
5. every UAV flies to its region's centre and pays ``Psi_flight`` per hop.

What a strategy returns is checked here, so a faulty plugin fails with a clear
message instead of a wrong simulation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavsim.plugin.errors import authored
from uavsim.physics.energy import hops as manhattan
from uavsim.physics.energy import residual_energy
from uavsim.plugin.errors import StrategyError, show
from uavsim.plugin.protocol import AllocationWeights, Situation


@dataclass(frozen=True)
class Allocation:
    """The emergency centre's decision for one lane, and its cost."""

    primary: int
    relay: int
    region: np.ndarray  # (N,) region served by each UAV
    cells: np.ndarray  # (N, 2) cell of each UAV after the flight (its region's centre)
    hops: np.ndarray  # (N,) hops flown (0 for a UAV that could not pay for its flight)
    energy_before: np.ndarray  # (N,) J
    energy_after: np.ndarray  # (N,) J, after paying for the flight
    alive: np.ndarray  # (N,) bool: could pay for the flight

    @property
    def is_relay(self) -> np.ndarray:
        return np.arange(len(self.region)) == self.relay


def _label(chosen, point: str) -> str:
    """``plugin 'P': POINT strategy 'NAME'``: who a message about the strategy at ``point`` blames."""
    return f"plugin {chosen.plugins[point]!r}: {point} strategy {chosen.names[point]!r}"


def _call(chosen, point: str, call: str, *args):
    """The strategy at ``point`` called on ``args``; what it raises is a StrategyError naming its plugin."""
    return authored(chosen.plugins[point], f"{point} strategy {chosen.names[point]!r}", call, getattr(chosen, point),
                    *args)


def _index(value, limit: int, what: str, strategy: str) -> int:
    try:
        i = int(value)
    except (TypeError, ValueError):
        raise StrategyError(f"{strategy} returned {show(value)} as {what}; expected an integer") from None
    if not 0 <= i < limit or i != value:
        raise StrategyError(f"{strategy} returned {show(value)} as {what}; expected 0..{limit - 1}")
    return i


def _indices(value, limit: int, what: str, strategy: str) -> list[int]:
    """``value``, a sequence of indices ``0..limit-1`` (each checked as by :func:`_index`)."""
    try:
        items = list(value) if not isinstance(value, (str, bytes, dict)) else None
    except TypeError:  # an int, None, a 0-d array: not a sequence
        items = None
    if items is None:
        kind = type(value).__name__
        raise StrategyError(f"{strategy} returned {show(value)} ({'an' if kind[0] in 'aeiou' else 'a'} {kind}); "
                            f"expected a sequence of {what}")
    return [_index(r, limit, f"one of {what}", strategy) for r in items]


def allocate(sit: Situation, chosen) -> Allocation:
    """Run the allocation with the strategies ``chosen`` (a :class:`uavsim.plugin.registry.Chosen`).

    The steps and their order are those of docs/model.md#emergency-centre.

    Only the UAVs with ``sit.alive`` take part: one relays, the others sense
    (as many sensing regions as there are live UAVs besides the relay, at most
    ``M - 1``). The others keep region ``-1`` (no task) and stay where they are.
    At a re-allocation (``sit.current_region`` given) a UAV that keeps its
    region stays at its cell; the others fly to their new region's centre.
    """
    n = len(sit.energy)
    m = len(sit.region_centres)
    live = np.flatnonzero(sit.alive)
    region = np.full(n, -1, dtype=np.int64)
    if len(live) == 0:
        return Allocation(primary=-1, relay=-1, region=region, cells=sit.positions.copy(),
                          hops=np.zeros(n, dtype=np.int64), energy_before=sit.energy.copy(),
                          energy_after=sit.energy.copy(), alive=np.zeros(n, dtype=bool))
    primary = _index(_call(chosen, "primary_region", "f(situation)", sit), m, "the primary region",
                     _label(chosen, "primary_region"))
    relay = _index(_call(chosen, "relay", "f(situation, primary)", sit, primary), n, "the relay UAV",
                   _label(chosen, "relay"))
    if not sit.alive[relay]:
        raise StrategyError(f"{_label(chosen, 'relay')} chose UAV {relay}, which cannot serve")

    k = min(len(live) - 1, m - 1)  # with more UAVs than regions the surplus stays idle
    name = _label(chosen, "sensing_regions")
    sensing = _indices(_call(chosen, "sensing_regions", "f(situation, primary, count)", sit, primary, k), m,
                       f"{k} sensing regions", name)
    if len(sensing) != k or len(set(sensing)) != k or primary in sensing:
        raise StrategyError(f"{name} returned {show(sensing)}; expected {k} distinct regions other than {primary}")

    uavs = np.array([u for u in live if u != relay], dtype=np.int64)[:k]
    regions = np.array(sensing, dtype=np.int64)
    # Built on demand: a strategy that reads np.asarray(weight) gets k x k, bipartite reads only pairs near each UAV.
    weight = AllocationWeights(sit.energy[uavs], sit.positions[uavs], sit.region_centres[regions], sit.flight_cost)
    name = _label(chosen, "sensing_allocation")
    assigned = _indices(_call(chosen, "sensing_allocation", "f(situation, uavs, regions, weight)", sit, uavs, regions,
                              weight), m, f"regions (one for each of the {k} sensing UAVs)", name)
    if sorted(assigned) != sorted(sensing):
        raise StrategyError(f"{name} returned {show(assigned)}; expected a permutation of {show(sensing)}")

    region[relay] = primary
    region[uavs] = assigned
    tasked = region >= 0
    cells = np.where(tasked[:, None], sit.region_centres[np.maximum(region, 0)], sit.positions)
    if sit.current_region is not None:
        # A UAV that keeps its region at a re-allocation stays where it is: no flight.
        keeps = tasked & (region == sit.current_region)
        cells = np.where(keeps[:, None], sit.positions, cells)
    flown = np.where(tasked, manhattan(sit.positions, cells), 0)
    after = residual_energy(sit.energy, flown, sit.flight_cost)
    alive = tasked & (after >= 0)
    # A UAV that cannot pay for the whole flight never arrives: it is dead where it stands.
    cells = np.where(alive[:, None], cells, sit.positions)
    after = np.where(alive, after, sit.energy)
    flown = np.where(alive, flown, 0)
    return Allocation(primary=primary, relay=relay, region=region, cells=cells, hops=flown,
                      energy_before=sit.energy.copy(), energy_after=after, alive=alive)
