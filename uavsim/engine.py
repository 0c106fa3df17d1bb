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

import gc
from dataclasses import dataclass, field
from functools import partial
from typing import Any, Callable

import numpy as np
import simpy

from . import rng as streams
from .controller import Allocation, StrategyError, allocate
from . import fleet
from .fleet import MobilitySpec, SlotView, start_rates
from . import metrics
from .channel import relay_rate
from .ratemap import Radio, lane_maps, relay_snr_maps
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
        self.half_slot = partial(self.env.timeout, 0.5)
        # The live arrays, packed for the compiled slot kernels; named views for everything else.
        self.F, self.B, self.I = fleet.stacks(self.lanes, self.uavs)
        self.energy, self.rate, self.prev_rate = self.F[fleet.ENERGY], self.F[fleet.RATE], self.F[fleet.PREV_RATE]
        self.alive, self.moved, self.sent = self.B[fleet.ALIVE], self.B[fleet.MOVED], self.B[fleet.SENT]
        self.is_relay = self.B[fleet.IS_RELAY]
        self.state, self.before = self.I[fleet.STATE], self.I[fleet.BEFORE]
        self.learns = self.B[fleet.LEARNS]
        self.spectrum = np.zeros(self.lanes, dtype=bool)
        self.slots_75 = metrics.slots_75(self.steps)
        self.reward = self.chosen.reward
        self.learn_act = self._learn_then_act

    def _learn_then_act(self, t, state, action, reward, next_state, mask, alive):
        self.agent.learn(t, state, action, reward, next_state, mask)
        return self.agent.act(t + 1, next_state, alive)

    def check(self, bad: int, deaths: int) -> int:
        """Refuse a mobility strategy that leaves the region; pass the number of deaths on."""
        if bad:
            raise StrategyError(f"mobility strategy {self.chosen.names['mobility']!r} chose an action "
                                "that leaves the region")
        return deaths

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
        self.is_relay[:] = np.arange(self.uavs)[None, :] == self.relay[:, None]
        origins = w.regions.origins()[self.region]
        self.start_energy = np.stack([a.energy_after for a in out])
        self.start_alive = np.stack([a.alive for a in out])
        # A UAV that could not pay for its flight is dead outside its region: it never acts,
        # and its state is only a placeholder (the region's centre).
        centre = np.array([w.regions.shape[0] // 2, w.regions.shape[1] // 2])
        local = np.where(self.start_alive[..., None], np.stack([a.cells for a in out]) - origins, centre)
        self.start_state = state_of(local, w.regions.shape)
        self.maps = np.stack([
            lane_maps(w.regions, w.radio, w.nodes, w.priority, a.region, a.relay, (1.0, 1.0)) for a in out
        ])
        # Unfaded SNRs of PT -> relay and relay -> PR at every cell of the relays' regions (for redraw_fading).
        self.relay_snr = relay_snr_maps(w.regions, w.radio, w.nodes["pt"], w.nodes["pr"],
                                        np.unique(self.relay_region()))
        self.agent.allocate(self.region.copy())
        return out

    def redraw_fading(self) -> None:
        """Slow Rayleigh fading: new ``Exp(1)`` gains on PT -> relay and relay -> PR for every lane."""
        if self.scenario["radio"]["fading"] == "none":
            return
        fade = self.fading.exponential(2)
        region = self.relay_region()
        self.maps[self.lane_index, self.relay] = relay_rate(fade[:, :1] * self.relay_snr[0][region],
                                                            fade[:, 1:] * self.relay_snr[1][region])

    def relay_region(self) -> np.ndarray:
        """The region each lane's relay serves, ``(lanes,)``."""
        return self.region[self.lane_index, self.relay]

    def reset(self) -> None:
        """Every UAV back to its post-allocation cell and energy (SPEC 7), episode sums to 0."""
        self.state[:] = self.start_state
        self.energy[:] = self.start_energy
        self.alive[:] = self.start_alive
        self.F[fleet.THROUGHPUT:] = 0.0
        self.I[fleet.MOVES:] = 0
        self.B[fleet.DIED] = False


def mission(env: simpy.Environment, b: Batch):
    """Allocate at time 0, then run every episode."""
    b.hook.uavsim_allocation(batch=b, time=env.now, allocations=b.allocate())
    for e in range(b.scenario["episodes"]):
        yield env.process(episode(env, b, e))


def episode(env: simpy.Environment, b: Batch, e: int):
    """One episode: reset, the first moves, ``steps`` slots, then the episode's record."""
    b.reset()
    b.agent.begin_episode(e, b.mobility_streams, b.steps)
    # A mobility agent may fuse learning from slot t with choosing the actions of t + 1.
    b.learn_act = getattr(b.agent, "learn_act", None) or b._learn_then_act
    b.hook.uavsim_episode_start(batch=b, episode=e)
    coherence = b.scenario["radio"]["coherence_slots"] or b.steps
    b.redraw_fading()
    # r(t-1) of the first slot is the rate at the episode's start cell (SPEC 5).
    b.prev_rate[:] = start_rates(b.maps, b.state)
    action = b.agent.act(0, b.state, b.alive)
    if b.check(*fleet.start_slot(b.I, b.B, b.F, action, b.available, b.next_state, b.move_cost,
                                 b.relay, b.tx_cost, b.spectrum)):
        depleted(env, b)
    for t in range(b.steps):
        if t and t % coherence == 0:
            b.redraw_fading()
        action = yield from slot(env, b, t, action)
    record = metrics.episode_record(b.runs, e, b.F, b.B, b.I, b.start_energy, b.region, b.steps, b.tx_cost)
    b.hook.uavsim_episode_end(batch=b, episode=e, record=record)
    b.progress(b.lanes)


def slot(env: simpy.Environment, b: Batch, t: int, action):
    """One slot of SPEC 6 for every lane at once. Returns the next actions.

    The UAVs have made the slot's moves, and whether each relay serves is known
    (:func:`uavsim.fleet.start_slot`). The arrays are updated in place by the
    compiled kernels of :mod:`uavsim.fleet`.
    """
    yield b.half_slot()  # first half: PT -> relay -> PR, where the relay serves

    yield b.half_slot()  # second half: sensing UAVs in turn, UAV i for lambda_i / 2
    died = fleet.sensing_phase(b.maps, b.I, b.B, b.F, b.spectrum, b.tx_cost, t, b.slots_75)
    # End of the slot: rewards, learning, and each UAV's next action and move.
    reward = b.reward(b.rate, b.prev_rate, b.moved)
    if b.trace:
        fleet.add_reward(reward, b.B, b.F)
        b.hook.uavsim_slot_end(batch=b, slot=SlotView(env.now, t, b.state, action, b.moved, b.sent,
                                                      b.rate, reward, b.energy, b.alive))
    if t + 1 < b.steps:
        action = b.learn_act(t, b.before, action, reward, b.state, b.learns, b.alive)
        if b.trace:  # the rewards are settled already
            bad, died_moving = fleet.start_slot(b.I, b.B, b.F, action, b.available, b.next_state,
                                                b.move_cost, b.relay, b.tx_cost, b.spectrum)
        else:
            bad, died_moving = fleet.end_slot(b.I, b.B, b.F, reward, action, b.available, b.next_state,
                                              b.move_cost, b.relay, b.tx_cost, b.spectrum)
        if bad:
            b.check(bad, 0)
        died += died_moving
    else:
        if not b.trace:
            fleet.add_reward(reward, b.B, b.F)
        b.agent.learn(t, b.before, action, reward, b.state, b.learns)
    if died:
        depleted(env, b)
    return action


def depleted(env: simpy.Environment, b: Batch) -> None:
    """Trigger the batch's depletion event with the UAVs that just died."""
    lanes, uavs = np.nonzero(b.B[fleet.DIED])
    b.depleted.succeed((env.now, lanes, uavs))
    b.depleted = env.event()


def battery(env: simpy.Environment, b: Batch):
    """Battery depletion as events: forward each one to ``uavsim_uav_depleted``."""
    while True:
        time, lanes, uavs = yield b.depleted
        b.hook.uavsim_uav_depleted(batch=b, time=time, lanes=lanes, uavs=uavs)


def run_batch(b: Batch) -> None:
    """Simulate a batch to the end of its last episode."""
    env = b.env
    env.process(battery(env, b))
    # Every slot allocates SimPy events, and each allocation burst would start a cyclic-garbage
    # scan of every object the process holds (numba's alone are many): up to a seventh of the
    # run time. A slot creates no cycles that outlive it, so the collector waits until the end.
    enabled = gc.isenabled()
    gc.disable()
    try:
        env.run(until=env.process(mission(env, b)))
    finally:
        if enabled:
            gc.enable()
