"""The SimPy engine: a batch of lanes (independent runs) advanced slot by slot.

Processes, one concern each:

* :func:`mission` allocates at time 0, then runs the episodes;
* :func:`episode` resets the UAVs and runs ``steps`` slots;
* :func:`slot` is one slot: the UAVs move at its start, the relay serves the
  primary network in the first half (PT -> relay -> PR), the sensing UAVs
  share the second half, and at its end the UAVs pay for their
  transmissions, receive their rewards and learn;
* :func:`battery` turns battery depletions into ``uavsim_uav_depleted`` calls.

One SimPy slot advances every lane of the batch at once.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import simpy

from . import rng as streams
from .controller import Allocation, StrategyError, allocate
from .fleet import MobilitySpec, SlotView, can_send, move, sensing_senders, slot_rates
from .metrics import EpisodeAccumulator
from .ratemap import Radio, lane_maps, relay_map
from .registry import EXTENSION_POINTS, Situation, StrategyRegistry
from .scenario import ScenarioError
from .topology import (Regions, action_tables, default_nodes, draw_fleet, ec_priority, random_nodes,
                       state_of)


@dataclass(frozen=True)
class World:
    """What every lane shares: geometry, fixed nodes, the fleet's initial draw."""

    regions: Regions
    nodes: dict  # pt, pr, ec: (3,) points in cell units
    cells: np.ndarray  # (N, 2) initial UAV cells
    energy: np.ndarray  # (N,) initial energies, J
    priority: np.ndarray  # (M,)
    radio: Radio


def build_world(s: dict) -> World:
    """Draw the topology from the scenario's seed (SPEC 1, 7)."""
    w = s["world"]
    grid, split = tuple(w["grid"]), tuple(w["regions"])
    regions = Regions(grid, split)
    g = streams.topology_stream(s["seed"])
    nodes = random_nodes(grid, w["h_uav"], g) if w["nodes"] == "random" else default_nodes(grid, w["h_uav"])
    for name in ("pt", "pr", "ec"):
        if w[name] is not None:
            nodes[name] = np.array(w[name], dtype=float)
    cells, energy = draw_fleet(grid, s["uav"]["count"], (s["uav"]["energy_min"], s["uav"]["energy_max"]), g)
    pmap = s["priority"]["map"]
    priority = np.array(pmap, dtype=float) if pmap is not None else ec_priority(regions, nodes["ec"], w["h_uav"])
    return World(regions, nodes, cells, energy, priority, Radio.from_scenario(s))


@dataclass(frozen=True)
class Chosen:
    """The strategies in force: what each extension point calls, and who offered it."""

    names: dict[str, str]
    plugins: dict[str, str]
    primary_region: Callable
    sensing_regions: Callable
    relay: Callable
    sensing_allocation: Callable
    mobility: Callable
    reward: Callable
    label: str  # the mode number, or "custom" when [strategies] departs from the preset


def strategy_names(registry: StrategyRegistry, s: dict, source: str = "<scenario>") -> tuple[dict, str]:
    """The strategy name for every extension point, and the mode label."""
    mode = s["mode"]
    if mode not in registry.modes:
        avail = ", ".join(map(str, sorted(registry.modes))) or "none"
        raise ScenarioError(source, "mode", f"mode {mode} is not defined by any plugin (available: {avail})")
    preset = registry.modes[mode]
    names = dict(preset)
    for point, name in s["strategies"].items():
        if name is None:
            continue
        if name not in registry.names(point):
            raise ScenarioError(source, f"strategies.{point}",
                                f"no strategy named {name!r} (available: {', '.join(registry.names(point))})")
        names[point] = name
    return names, (str(mode) if names == preset else "custom")


def choose(registry: StrategyRegistry, s: dict, source: str = "<scenario>") -> Chosen:
    """Instantiate the strategies the scenario asks for."""
    names, label = strategy_names(registry, s, source)
    impl, plugins = {}, {}
    for point in EXTENSION_POINTS:
        strat = registry.get(point, names[point])
        params = dict(s["plugin"].get(names[point], {}))
        if point in ("mobility", "reward"):
            params = {**s["learning"], **params}
        impl[point] = strat.factory(params)
        plugins[point] = strat.plugin
    return Chosen(names=names, plugins=plugins, label=label, **impl)


@dataclass
class Batch:
    """The lanes simulated together and their live arrays ``(lanes, uavs)``."""

    scenario: dict
    world: World
    chosen: Chosen
    runs: list[int]
    hook: Any  # the plugin manager's hook relay
    sink: Any  # where the metrics plugin puts episode records
    progress: Callable[[int], None] = lambda n: None
    label: str = ""
    env: simpy.Environment = field(default_factory=simpy.Environment)

    def __post_init__(self) -> None:
        s = self.scenario
        self.label = self.label or self.chosen.label
        self.lanes, self.uavs = len(self.runs), s["uav"]["count"]
        self.steps = s["steps"]
        self.move_cost, self.tx_cost = s["energy"]["move_j"], s["energy"]["tx_j"]
        self.available, self.next_state = action_tables(self.world.regions.shape)
        self.lane_index = np.arange(self.lanes)
        self.fading = streams.LaneStreams(s["seed"], self.runs, streams.FADING)
        self.mobility_streams = streams.LaneStreams(s["seed"], self.runs, streams.MOBILITY)
        spec = MobilitySpec(self.lanes, self.uavs, self.world.regions.shape, self.available, self.next_state)
        self.agent = self.chosen.mobility(spec)
        self.trace = bool(self.hook.uavsim_slot_end.get_hookimpls())
        self.depleted = self.env.event()

    # -- allocation ---------------------------------------------------------
    def allocate(self) -> list[Allocation]:
        """The emergency centre's allocation for every lane, from the fleet's current state."""
        w = self.world
        out = []
        for lane, run in enumerate(self.runs):
            sit = Situation(
                region_centres=w.regions.centres(), region_shape=w.regions.shape, priority=w.priority,
                positions=w.cells, energy=w.energy, alive=np.ones(self.uavs, dtype=bool),
                pt=w.nodes["pt"], pr=w.nodes["pr"], ec=w.nodes["ec"], h_uav=w.radio.h_uav,
                flight_cost=self.scenario["energy"]["flight_j"],
                rng=streams.run_stream(self.scenario["seed"], run, streams.ALLOCATION),
            )
            out.append(allocate(sit, self.chosen))
        self.allocations = out
        self.region = np.stack([a.region for a in out])
        self.relay = np.array([a.relay for a in out])
        self.is_relay = np.arange(self.uavs)[None, :] == self.relay[:, None]
        origins = w.regions.origins()[self.region]
        self.start_state = state_of(np.stack([a.cells for a in out]) - origins, w.regions.shape)
        self.start_energy = np.stack([a.energy_after for a in out])
        self.start_alive = np.stack([a.alive for a in out])
        self.maps = np.stack([
            lane_maps(w.regions, w.radio, w.nodes, w.priority, a.region, a.relay, (1.0, 1.0)) for a in out
        ])
        self.agent.allocate(self.region.copy())
        return out

    def redraw_fading(self) -> None:
        """Slow Rayleigh fading: new ``Exp(1)`` gains on PT -> relay and relay -> PR for every lane."""
        if self.scenario["radio"]["fading"] == "none":
            return
        fade = self.fading.exponential(2)
        w = self.world
        for lane in range(self.lanes):
            r = self.relay[lane]
            self.maps[lane, r] = relay_map(w.regions, int(self.region[lane, r]), w.radio,
                                           w.nodes["pt"], w.nodes["pr"], fade[lane])

    def reset(self) -> None:
        """Every UAV back to its post-allocation cell and energy (SPEC 7)."""
        self.state = self.start_state.copy()
        self.energy = self.start_energy.copy()
        self.alive = self.start_alive.copy()


def mission(env: simpy.Environment, b: Batch):
    """Allocate at time 0, then run every episode."""
    b.hook.uavsim_allocation(batch=b, time=env.now, allocations=b.allocate())
    for e in range(b.scenario["episodes"]):
        yield env.process(episode(env, b, e))


def episode(env: simpy.Environment, b: Batch, e: int):
    """One episode: reset, then ``steps`` slots, then the episode's record."""
    b.reset()
    b.agent.begin_episode(e, b.mobility_streams, b.steps)
    b.acc = EpisodeAccumulator(b.lanes, b.uavs, b.steps, b.energy)
    b.hook.uavsim_episode_start(batch=b, episode=e)
    coherence = b.scenario["radio"]["coherence_slots"] or b.steps
    for t in range(b.steps):
        if t % coherence == 0:
            b.redraw_fading()
            if t == 0:
                # r(t-1) of the first slot is the rate at the episode's start cell (SPEC 5).
                b.prev_rate = slot_rates(b.maps, b.state, b.alive)
        yield from slot(env, b, t)
    record = b.acc.record(b.runs, e, b.is_relay, b.region, b.energy, b.tx_cost)
    b.hook.uavsim_episode_end(batch=b, episode=e, record=record)
    b.progress(b.lanes)


def slot(env: simpy.Environment, b: Batch, t: int):
    """One slot of SPEC 6, for every lane at once."""
    before, alive_before = b.state, b.alive
    action = b.agent.act(t, b.state, b.alive)
    if not np.all(b.available[b.state, action] | ~b.alive):
        raise StrategyError(f"mobility strategy {b.chosen.names['mobility']!r} chose an action "
                            "that leaves the region")
    b.state, b.energy, b.alive, moved, died = move(b.state, b.energy, b.alive, action,
                                                   b.next_state, b.move_cost)

    yield env.timeout(0.5)  # first half: PT -> relay -> PR
    able = can_send(b.energy, b.alive, b.tx_cost)
    spectrum = able[b.lane_index, b.relay][:, None]

    yield env.timeout(0.5)  # second half: sensing UAVs in turn, UAV i for lambda_i / 2
    sent = np.where(b.is_relay, able, sensing_senders(able, b.is_relay, spectrum))
    # A UAV that had to send but could not pay for it is dead (SPEC 3).
    starved = b.alive & ~able & (b.is_relay | spectrum)
    died = died | starved
    b.alive = b.alive & ~starved
    b.energy = b.energy - b.tx_cost * sent
    rate = slot_rates(b.maps, b.state, sent)
    learns = alive_before & b.alive
    reward = np.where(learns, b.chosen.reward(rate, b.prev_rate, moved), 0.0)
    b.agent.learn(t, before, action, reward, b.state, learns)
    b.prev_rate = rate
    b.acc.add(t, rate, reward, moved, sent, b.energy)
    if died.any():
        lanes, uavs = np.nonzero(died)
        b.depleted.succeed((env.now, lanes, uavs))
        b.depleted = env.event()
    if b.trace:
        b.hook.uavsim_slot_end(batch=b, slot=SlotView(env.now, t, b.state, action, moved, sent, rate,
                                                      reward, b.energy, b.alive))


def battery(env: simpy.Environment, b: Batch):
    """Battery depletion as events: forward each one to ``uavsim_uav_depleted``."""
    while True:
        time, lanes, uavs = yield b.depleted
        b.hook.uavsim_uav_depleted(batch=b, time=time, lanes=lanes, uavs=uavs)


def run_batch(b: Batch) -> None:
    """Simulate a batch to the end of its last episode."""
    env = b.env
    env.process(battery(env, b))
    env.run(until=env.process(mission(env, b)))
