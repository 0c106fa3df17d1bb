"""Extension points and the registry of strategies offered by plugins.

An extension point is a place where the model leaves a decision to a strategy.
A strategy is offered by a plugin's ``uavsim_strategies`` hook as a
:class:`Strategy`; its ``factory(params)`` returns what the point expects:

``primary_region``
    ``f(situation) -> int``: the region whose centre the relay serves
    (eq:searchprimary's region).
``sensing_regions``
    ``f(situation, primary, count) -> sequence of int``: the ``count``
    regions the sensing UAVs will serve (distinct, not ``primary``).
``relay``
    ``f(situation, primary) -> int``: the UAV that relays for the primary
    network (eq:searchprimary).
``sensing_allocation``
    ``f(situation, uavs, regions, weight) -> sequence of int``: a region
    (an element of ``regions``) for each UAV of ``uavs``, all distinct.
    ``weight[i, j] = E_i - hops_i(regions[j]) * Psi_flight``
    (eq:searchsecondary).
``mobility``
    ``f(spec) -> agent`` with a :class:`uavsim.slotkernels.MobilitySpec`; the agent
    moves the UAVs of every lane inside their regions (see
    :class:`Mobility`).
``reward``
    ``f(rate, previous_rate, moved) -> ndarray``: the per-slot reward of every
    UAV of every lane (eq:reward), arrays of shape ``(lanes, uavs)``.

Allocation strategies see one lane (one run) at a time; they run once per
(re-)allocation, never in the slot loop. ``mobility`` and ``reward`` see whole
batches and run every slot: they must be vectorised over lanes and UAVs.
When the reward and the agent's ``learn_act`` are both ``functools.partial``
objects of module-level ``numba.njit`` functions, the engine compiles them
into one call per slot with its own kernels (:mod:`uavsim.fusion`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Protocol

import numpy as np

from uavsim.physics.topology import local_cells

if TYPE_CHECKING:  # the engine fills it in; the registry itself needs no physics
    from uavsim.physics.ratemap import RateModel
from uavsim.io.params import ParameterSet, available

EXTENSION_POINTS: dict[str, str] = {
    "primary_region": "region served by the relay UAV",
    "sensing_regions": "regions served by the sensing UAVs",
    "relay": "UAV that relays for the primary network",
    "sensing_allocation": "assignment of sensing UAVs to sensing regions",
    "mobility": "movement of each UAV inside its region (one agent per UAV)",
    "reward": "per-slot reward from rates and moves",
}


@dataclass(frozen=True)
class Strategy:
    """A named strategy for one extension point."""

    point: str
    name: str
    factory: Callable[[dict], Any]
    description: str
    plugin: str = ""  # filled in by the registry: the plugin that offered it


@dataclass(frozen=True)
class DisasterModel:
    """A named disaster model.

    ``factory(params, regions, rng)`` returns an object with ``priority()``,
    the current priority of every region ``(M,)``, and ``step()``, which
    advances the hazard by one step (``disaster.every`` slots) drawing from
    ``rng`` (the run's disaster stream) and returns the new priorities.
    It may also offer ``hazard()``, the hazard on the grid ``(L1, L2)``: 1 where
    it is active, -1 where it has passed, 0 elsewhere; ``run --positions``
    records it for ``uavsim animate``.
    """

    name: str
    factory: Callable[..., Any]
    description: str
    plugin: str = ""


@dataclass(frozen=True)
class Situation:
    """What the emergency centre knows when it allocates, for one lane (run).

    Positions are cell coordinates ``(x, y)``; ``energy`` is in joules.
    ``rng`` is the lane's allocation stream: random strategies must draw from
    it and from nothing else, so that a run never depends on other runs.

    ``rates`` is the scenario's rate model (:class:`uavsim.physics.ratemap.RateModel`,
    set by the engine): ``rates.relay_rate(cells)`` is R_PU (eq:R_PU) and
    ``rates.sensing_rate(cells, share)`` is R_SE (eq:R_SE) of a UAV hovering
    over each of ``cells`` (any ``(..., 2)`` array), unfaded, with the nodes
    where they are now. ``region_cells(r)`` gives every cell of region ``r``.
    """

    region_centres: np.ndarray  # (M, 2) int, centre cell of each region
    region_shape: tuple[int, int]  # (R1, R2) cells
    priority: np.ndarray  # (M,) >= 0
    positions: np.ndarray  # (N, 2) int, current cell of each UAV
    energy: np.ndarray  # (N,) J
    alive: np.ndarray  # (N,) bool
    pt: np.ndarray  # (3,) primary transmitter, cell units
    pr: np.ndarray  # (3,) primary receiver
    ec: np.ndarray  # (3,) emergency centre
    h_uav: float
    flight_cost: float  # Psi_flight, J per hop
    rng: np.random.Generator
    current_region: np.ndarray | None = None  # (N,) region each UAV serves now (-1: none); None at the start
    rates: "RateModel | None" = None  # the scenario's rates at any cells (eq:R_PU, eq:R_SE)

    def hops(self, uavs, regions) -> np.ndarray:
        """Manhattan hops from each UAV in ``uavs`` to each region centre: ``(len(uavs), len(regions))``."""
        p = self.positions[np.asarray(uavs)]
        c = self.region_centres[np.asarray(regions)]
        # Coordinate by coordinate: no (k, k, 2) temporary (1,000 UAVs: a third of the time, half the memory).
        return np.abs(p[:, None, 0] - c[None, :, 0]) + np.abs(p[:, None, 1] - c[None, :, 1])

    def region_cells(self, region: int) -> np.ndarray:
        """Every cell of ``region``, ``(R1*R2, 2)``, in state order (``s = lx * R2 + ly``)."""
        r1, r2 = self.region_shape
        return self.region_centres[region] - np.array([r1 // 2, r2 // 2]) + local_cells(self.region_shape)


class Mobility(Protocol):
    """A batch of learning agents, one per UAV per lane.

    States are cell indices inside the UAV's region (``0 .. R1*R2-1``),
    actions ``0 Up, 1 Down, 2 Left, 3 Right, 4 Stay``. The agent must only
    choose actions with ``spec.available[state, action]`` true.
    """

    def allocate(self, region: np.ndarray) -> None:
        """New regions ``(lanes, uavs)`` after an allocation."""

    def begin_episode(self, episode: int, streams, steps: int) -> None:
        """Draw what the episode needs from ``streams`` (one generator per lane)."""

    def act(self, t: int, state: np.ndarray, alive: np.ndarray) -> np.ndarray:
        """Actions ``(lanes, uavs)`` for slot ``t``; ignored where not ``alive``."""

    def learn(self, t, state, action, reward, next_state, mask) -> None:
        """Learn from the slot's transitions where ``mask`` is true."""

    def greedy(self, state: np.ndarray) -> np.ndarray:
        """The greedy action in ``state`` (for analysis; no exploration)."""


class StrategyRegistry:
    """All strategies and mode presets offered by the registered plugins."""

    def __init__(self) -> None:
        self._by_point: dict[str, dict[str, Strategy]] = {p: {} for p in EXTENSION_POINTS}
        self.modes: dict[int, dict[str, str]] = {}
        self.mode_plugin: dict[int, str] = {}
        self.disasters: dict[str, DisasterModel] = {}
        self.parameters = ParameterSet()  # what plugins declared through uavsim_addparameters

    def table_names(self) -> set[str]:
        """Names a ``[plugin.NAME]`` table may have: every strategy, disaster model and declaring owner."""
        return ({s.name for s in self} | set(self.disasters) | set(self.parameters.owners))

    def add_disaster(self, model: "DisasterModel") -> None:
        if model.name in self.disasters:
            raise ValueError(f"disaster model {model.name!r} is offered by both "
                             f"{self.disasters[model.name].plugin!r} and {model.plugin!r}")
        self.disasters[model.name] = model

    def disaster(self, name: str) -> "DisasterModel":
        try:
            return self.disasters[name]
        except KeyError:
            raise KeyError(f"no disaster model named {name!r} {available(sorted(self.disasters))}") from None

    def add(self, strategy: Strategy) -> None:
        if strategy.point not in self._by_point:
            raise ValueError(
                f"plugin {strategy.plugin!r} offers strategy {strategy.name!r} for unknown "
                f"extension point {strategy.point!r} (known: {', '.join(EXTENSION_POINTS)})"
            )
        known = self._by_point[strategy.point]
        if strategy.name in known:
            raise ValueError(
                f"strategy {strategy.point}={strategy.name!r} is offered by both "
                f"{known[strategy.name].plugin!r} and {strategy.plugin!r}"
            )
        known[strategy.name] = strategy

    def add_modes(self, modes: dict, plugin: str) -> None:
        for number, preset in modes.items():
            if isinstance(number, bool) or not isinstance(number, int) or not 0 <= number <= 10**6:
                raise ValueError(f"mode {number!r} of {plugin!r} is not an integer in [0, 1e6]")
            if not isinstance(preset, dict) or not all(isinstance(v, str) for v in preset.values()):
                raise ValueError(f"mode {number} of {plugin!r} must map extension points to strategy names")
            if number in self.modes:
                raise ValueError(
                    f"mode {number} is defined by both {self.mode_plugin[number]!r} and {plugin!r}"
                )
            missing = set(EXTENSION_POINTS) - set(preset)
            if missing:
                raise ValueError(f"mode {number} of {plugin!r} names no strategy for {sorted(missing)}")
            self.modes[int(number)] = dict(preset)
            self.mode_plugin[int(number)] = plugin

    def names(self, point: str) -> list[str]:
        return sorted(self._by_point[point])

    def get(self, point: str, name: str) -> Strategy:
        try:
            return self._by_point[point][name]
        except KeyError:
            raise KeyError(
                f"no {point} strategy named {name!r} {available(self.names(point))}"
            ) from None

    def __iter__(self):
        for point in EXTENSION_POINTS:
            for name in sorted(self._by_point[point]):
                yield self._by_point[point][name]
