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

import dataclasses
import gc
from dataclasses import dataclass, field
from functools import partial
from typing import Any, Callable

import numpy as np
import simpy

from . import dynamics, fleet, fusion, interrupt, metrics
from . import rng as streams
from .channel import relay_rate
from .controller import Allocation, StrategyError, allocate
from .fleet import MobilitySpec, SlotView, start_rates
from .ratemap import Radio, RateModel, lane_maps, relay_snrs
from .registry import EXTENSION_POINTS, Situation, StrategyRegistry
from .scenario import ScenarioError, parameters_for
from .topology import (Regions, action_tables, default_nodes, draw_fleet, ec_priority, local_cells,
                       random_nodes, state_of)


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
    disaster: Callable | None = None  # factory of the scenario's disaster model, if any


def strategy_names(registry: StrategyRegistry, s: dict, source: str = "<scenario>") -> tuple[dict, str]:
    """The strategy name for every extension point, and the mode label."""
    mode = s["mode"]
    if mode not in registry.modes:
        avail = ", ".join(map(str, sorted(registry.modes))) or "none"
        raise ScenarioError(source, "mode", f"mode {mode} is not defined by any plugin (available: {avail})")
    preset = registry.modes[mode]
    for point in EXTENSION_POINTS:
        if preset[point] not in registry.names(point):
            # A plugin's mode may name a strategy that no loaded plugin offers.
            raise ScenarioError(source, "mode", f"mode {mode} (from plugin {registry.mode_plugin[mode]!r}) names "
                                f"{point} strategy {preset[point]!r}, which no loaded plugin offers "
                                f"(available: {', '.join(registry.names(point)) or 'none'})")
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
        # Declared defaults, then (mobility, reward) the [learning] table, then [plugin.NAME].
        params = parameters_for(registry, names[point], s, learning=point in ("mobility", "reward"))
        impl[point] = strat.factory(params)
        plugins[point] = strat.plugin
    model = s["disaster"]["model"]
    if model is not None:
        try:
            found = registry.disaster(model)
        except KeyError as exc:
            raise ScenarioError(source, "disaster.model", str(exc).strip("'\"")) from None
        names["disaster"], plugins["disaster"] = model, found.plugin
        impl["disaster"] = found.factory
    return Chosen(names=names, plugins=plugins, label=label, **impl)


#: The most UAVs (lanes x UAVs) one batch holds by default. A slot makes several passes over the
#: batch's per-UAV arrays (about 300 bytes per UAV); beyond about 1,000 UAVs they fall out of the
#: core's L2 cache and a UAV-step costs up to twice as much (1,000 UAVs x 20 runs in one batch: 85 ns,
#: one run per batch: 40 ns). Larger fleets therefore run their runs a few at a time, which never
#: changes the results.
LANE_UAVS = 1024


def batch_uavs(s: dict) -> int:
    """UAV columns of a batch: the fleet, plus every UAV that joins later."""
    return s["uav"]["count"] + sum(1 for ev in s["events"] if ev["kind"] == "uav_join")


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
    first_allocations: dict = field(default_factory=dict)  # see _first_allocation; the session shares one

    def __post_init__(self) -> None:
        s = self.scenario
        self.label = self.label or self.chosen.label
        # UAVs that join later have their columns from the start, inactive until they join.
        self.lanes, self.uavs = len(self.runs), batch_uavs(s)
        self.steps = s["steps"]
        self.move_cost, self.tx_cost = s["energy"]["move_j"], s["energy"]["tx_j"]
        self.available, self.next_state = action_tables(self.world.regions.shape)
        self.lane_index = np.arange(self.lanes)
        self.fading = streams.LaneStreams(s["seed"], self.runs, streams.FADING)
        self.mobility_streams = streams.LaneStreams(s["seed"], self.runs, streams.MOBILITY)
        self.allocation_streams = [streams.run_stream(s["seed"], r, streams.ALLOCATION) for r in self.runs]
        n0, lanes, w = s["uav"]["count"], self.lanes, self.world
        self.joined = np.zeros((lanes, self.uavs), dtype=bool)
        self.joined[:, :n0] = True
        self.failed = np.zeros((lanes, self.uavs), dtype=bool)
        self.initial_energy = np.concatenate([w.energy, np.zeros(self.uavs - n0)])
        self.home = np.zeros((lanes, self.uavs, 2), dtype=np.int64)
        self.home[:, :n0] = w.cells
        self.local = local_cells(w.regions.shape)
        self.nodes = [{k: v.copy() for k, v in w.nodes.items()} for _ in range(lanes)]
        self.priority = np.tile(w.priority, (lanes, 1))
        self.region = np.full((lanes, self.uavs), -1, dtype=np.int64)
        self.relay = np.full(lanes, -1, dtype=np.int64)
        self.start_state = np.zeros((lanes, self.uavs), dtype=np.int64)
        self.start_energy = np.zeros((lanes, self.uavs))
        self.start_alive = np.zeros((lanes, self.uavs), dtype=bool)
        self.maps = np.zeros((lanes, self.uavs, w.regions.states))
        self.relay_snr = np.zeros((2, lanes, w.regions.states))  # unfaded SNRs PT -> relay, relay -> PR
        self.fade = np.ones((lanes, 2))
        self.allocations: list = [None] * lanes
        self.allocation_count = np.zeros(lanes, dtype=np.int64)
        self.baseline: list = [None] * lanes  # (priority, nodes) at the last allocation
        self.fleet_changes = np.zeros(lanes, dtype=np.int64)
        self.dynamic = dynamics.is_dynamic(s)
        if self.dynamic:
            self.timeline = np.zeros((s["episodes"] * s["steps"], lanes))  # sum throughput per slot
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
        self.state, self.before, self.action = self.I[fleet.STATE], self.I[fleet.BEFORE], self.I[fleet.ACTION]
        self.learns = self.B[fleet.LEARNS]
        self.spectrum = np.zeros(self.lanes, dtype=bool)
        self.slots_75 = metrics.slots_75(self.steps)
        self.reward = self.chosen.reward
        self.learn_act = self._learn_then_act
        self.slot_end = None  # the fused slot end, set at each episode's start
        self._maps_memo: dict = {}
        # The slot kernels with the arrays they always work on bound once (the arrays change in place).
        self.sensing_phase = partial(fleet.sensing_phase, self.maps, self.I, self.B, self.F, self.spectrum,
                                     self.tx_cost, self.slots_75)
        self.end_slot = partial(fleet.end_slot, self.I, self.B, self.F, self.available, self.next_state,
                                self.move_cost, self.relay, self.tx_cost, self.spectrum)

    def _learn_then_act(self, t, state, action, reward, next_state, mask, alive):
        self.agent.learn(t, state, action, reward, next_state, mask)
        return self.agent.act(t + 1, next_state, alive)

    def fused_slot_end(self):
        """The slot's end as one compiled call with the batch's arrays bound, or None (see :mod:`uavsim.fusion`)."""
        fused = fusion.fuse(self.reward, self.learn_act)
        if fused is None:
            return None
        kernel, reward_args, mobility_args = fused
        return partial(kernel, self.maps, self.I, self.B, self.F, self.spectrum, self.tx_cost, self.slots_75,
                       self.available, self.next_state, self.move_cost, self.relay, reward_args, mobility_args)

    def check(self, bad: int, deaths: int) -> int:
        """Refuse a mobility strategy that leaves the region; pass the number of deaths on."""
        if bad:
            raise StrategyError(f"mobility strategy {self.chosen.names['mobility']!r} chose an action "
                                "that leaves the region")
        return deaths

    # -- allocation ---------------------------------------------------------
    def cells(self, lane: int) -> np.ndarray:
        """Current cell of every UAV of ``lane``, ``(N, 2)``: in its region, or where it stands without one."""
        regions = self.world.regions
        tasked = self.region[lane] >= 0
        inside = regions.origins()[np.maximum(self.region[lane], 0)] + self.local[self.state[lane]]
        return np.where(tasked[:, None], inside, self.home[lane])

    def candidates(self, lane: int) -> np.ndarray:
        """UAVs of ``lane`` that can take a task: joined, not failed, alive or waiting for a task."""
        return self.joined[lane] & ~self.failed[lane] & (self.alive[lane] | (self.region[lane] < 0)) \
            & (self.energy[lane] > 0)

    def allocate_lane(self, lane: int, time: float, first: bool = False) -> Allocation:
        """The emergency centre (re-)allocates ``lane`` from its current positions and energies (SPEC 4, 8)."""
        w = self.world
        s = self.scenario
        self.allocation_count[lane] += 1
        sit = Situation(
            region_centres=w.regions.centres(), region_shape=w.regions.shape, priority=self.priority[lane].copy(),
            positions=self.home[lane].copy() if first else self.cells(lane),
            energy=self.initial_energy.copy() if first else self.energy[lane].copy(),
            alive=self.joined[lane].copy() if first else self.candidates(lane),
            pt=self.nodes[lane]["pt"], pr=self.nodes[lane]["pr"], ec=self.nodes[lane]["ec"], h_uav=w.radio.h_uav,
            flight_cost=s["energy"]["flight_j"], rng=self.allocation_streams[lane],
            current_region=None if first else self.region[lane].copy(),
            rates=RateModel(w.radio, *(self.nodes[lane][k].copy() for k in ("pt", "pr", "ec"))),
        )
        a = self._first_allocation(sit) if first else allocate(sit, self.chosen)
        self.region[lane] = a.region
        self.relay[lane] = a.relay
        self.is_relay[lane] = np.arange(self.uavs) == a.relay
        self.home[lane] = a.cells
        centre = np.array([w.regions.shape[0] // 2, w.regions.shape[1] // 2])
        local = np.where(a.alive[:, None], a.cells - w.regions.origins()[np.maximum(a.region, 0)], centre)
        self.start_state[lane] = state_of(local, w.regions.shape)
        self.start_energy[lane] = a.energy_after
        self.start_alive[lane] = a.alive & ~self.failed[lane]
        self.maps[lane], self.relay_snr[:, lane] = self.rate_maps(lane, a)
        # The UAVs are now where the allocation put them, with what the flight left them.
        self.state[lane] = self.start_state[lane]
        self.energy[lane] = self.start_energy[lane]
        self.alive[lane] = self.start_alive[lane]
        speed = s["dynamics"]["speed"]
        self.I[fleet.FLIGHT, lane] = np.ceil(a.hops / speed).astype(np.int64) if speed > 0 and not first else 0
        self.allocations[lane] = a
        self.baseline[lane] = (self.priority[lane].copy(), {k: v.copy() for k, v in self.nodes[lane].items()})
        self.fleet_changes[lane] = 0
        for u in np.flatnonzero(self.joined[lane]):
            role = ("relay" if u == a.relay else "sensing" if a.region[u] >= 0
                    else "failed" if self.failed[lane, u] else "idle")
            self.sink.add_allocation(self.label, (time, self.runs[lane], int(u), role, int(a.region[u]),
                                                  float(a.energy_after[u]), int(a.hops[u])))
        return a

    def _first_allocation(self, sit: Situation) -> Allocation:
        """The allocation at time 0, computed once for all lanes (and batches) when no strategy drew from the stream.

        At time 0 every run of a mode sees the same world (topology comes from
        the scenario seed); only its allocation stream differs. Strategies must
        draw their randomness from that stream and from nothing else, so when
        one lane's allocation left its stream untouched, every lane with the
        same situation gets that allocation. (At 1,000 UAVs one allocation
        costs about 0.1 s: 20 runs would repeat it 20 times.) The key holds the
        mode's label, which fixes the strategies and their parameters within a
        session, and everything the situation holds but the stream.
        """
        # Lanes can differ at time 0 (a disaster model sets each lane's priorities from its own stream).
        key = (self.label, sit.flight_cost, sit.h_uav, sit.region_shape, b"".join(
            np.ascontiguousarray(x).tobytes() for x in (sit.region_centres, sit.priority, sit.positions, sit.energy,
                                                        sit.alive, sit.pt, sit.pr, sit.ec)))
        if key in self.first_allocations:
            # A lane's own Allocation object (sharing the arrays): observers tell lanes apart by identity.
            return dataclasses.replace(self.first_allocations[key])
        before = sit.rng.bit_generator.state
        a = allocate(sit, self.chosen)
        if sit.rng.bit_generator.state == before:
            self.first_allocations[key] = a
        return a

    def rate_maps(self, lane: int, a: Allocation) -> tuple[np.ndarray, np.ndarray]:
        """The lane's rate maps and its relay's unfaded SNRs under allocation ``a``.

        Lanes share the world, so lanes with the same allocation, nodes and
        priorities (every run of a deterministic mode) share one computation.
        """
        w, nodes = self.world, self.nodes[lane]
        key = (a.region.tobytes(), int(a.relay), self.priority[lane].tobytes(),
               *(nodes[k].tobytes() for k in sorted(nodes)))
        if key not in self._maps_memo:
            if len(self._maps_memo) >= 64:  # dynamic scenarios: nodes and priorities keep changing
                self._maps_memo.clear()
            maps = lane_maps(w.regions, w.radio, nodes, self.priority[lane], a.region, a.relay, (1.0, 1.0))
            snrs = relay_snrs(w.regions, int(a.region[a.relay]), w.radio, nodes["pt"], nodes["pr"]) \
                if a.relay >= 0 else 0.0
            self._maps_memo[key] = (maps, snrs)
        return self._maps_memo[key]

    def allocate(self) -> list[Allocation]:
        """The emergency centre's first allocation, for every lane, at time 0."""
        out = [self.allocate_lane(lane, 0.0, first=True) for lane in range(self.lanes)]
        self.agent.allocate(self.region.copy())
        return out

    def redraw_fading(self) -> None:
        """Slow Rayleigh fading: new ``Exp(1)`` gains on PT -> relay and relay -> PR for every lane."""
        if self.scenario["radio"]["fading"] == "none":
            return
        self.fade[:] = self.fading.exponential(2)
        self.apply_fading()

    def apply_fading(self, lanes=None) -> None:
        """The relays' rate maps under the current fading draw (all lanes, or ``lanes``)."""
        if self.scenario["radio"]["fading"] == "none":
            return
        lanes = self.lane_index if lanes is None else np.asarray(lanes, dtype=np.int64)
        lanes = lanes[self.relay[lanes] >= 0]
        self.maps[lanes, self.relay[lanes]] = relay_rate(self.fade[lanes, :1] * self.relay_snr[0, lanes],
                                                         self.fade[lanes, 1:] * self.relay_snr[1, lanes])

    def reset(self) -> None:
        """Every UAV back to its post-allocation cell and energy (SPEC 7), episode sums to 0.

        A UAV that failed stays failed.
        """
        self.state[:] = self.start_state
        self.energy[:] = self.start_energy
        self.alive[:] = self.start_alive & ~self.failed
        self.I[fleet.FLIGHT] = 0
        self.F[fleet.THROUGHPUT:] = 0.0
        self.I[fleet.MOVES:] = 0
        self.B[fleet.DIED] = False


def mission(env: simpy.Environment, b: Batch):
    """Allocate at time 0, then run every episode (and, in a dynamic scenario, its processes)."""
    if b.dynamic:
        dynamics.prepare(b)
    b.hook.uavsim_allocation(batch=b, time=env.now, allocations=b.allocate())
    if b.dynamic:
        dynamics.start(env, b)
    for e in range(b.scenario["episodes"]):
        yield env.process(episode(env, b, e))
    if b.dynamic:
        for lane, run in enumerate(b.runs):
            b.sink.timeline[(b.label, run)] = b.timeline[:, lane].copy()


def episode(env: simpy.Environment, b: Batch, e: int):
    """One episode: reset, the first moves, ``steps`` slots, then the episode's record."""
    b.reset()
    if b.dynamic and e > 0 and b.scenario["dynamics"]["check_every"] == 0:
        dynamics.check_all(b, env.now)  # Algorithm 1: at the start of every episode
    b.agent.begin_episode(e, b.mobility_streams, b.steps)
    # A mobility agent may fuse learning from slot t with choosing the actions of t + 1.
    b.learn_act = getattr(b.agent, "learn_act", None) or b._learn_then_act
    b.slot_end = None if b.trace else b.fused_slot_end()
    b.hook.uavsim_episode_start(batch=b, episode=e)
    coherence = b.scenario["radio"]["coherence_slots"] or b.steps
    b.redraw_fading()
    # r(t-1) of the first slot is the rate at the episode's start cell (SPEC 5).
    b.prev_rate[:] = start_rates(b.maps, b.state)
    action = b.agent.act(0, b.state, b.alive)
    b.action[:] = action
    if b.check(*fleet.start_slot(b.I, b.B, b.F, action, b.available, b.next_state, b.move_cost,
                                 b.relay, b.tx_cost, b.spectrum)):
        depleted(env, b)
    # Look for Ctrl-C / SIGTERM about every million UAV-slots (a few ms), so that a long episode stops soon.
    poll = max(1, (1 << 20) // max(1, b.lanes * b.uavs))
    for t in range(b.steps):
        if t and t % coherence == 0:
            b.redraw_fading()
        if not t % poll:
            interrupt.check()
        action = yield from slot(env, b, t, action)
    record = metrics.episode_record(b.runs, e, b.F, b.B, b.I, b.start_energy, b.region, b.steps, b.tx_cost,
                                    b.failed)
    b.hook.uavsim_episode_end(batch=b, episode=e, record=record)
    b.progress(b.lanes)
    interrupt.check()


def slot(env: simpy.Environment, b: Batch, t: int, action):
    """One slot of SPEC 6 for every lane at once. Returns the next actions.

    The UAVs have made the slot's moves, and whether each relay serves is known
    (:func:`uavsim.fleet.start_slot`). The arrays are updated in place by the
    compiled kernels of :mod:`uavsim.fleet`.
    """
    yield b.half_slot()  # first half: PT -> relay -> PR, where the relay serves

    yield b.half_slot()  # second half: sensing UAVs in turn, UAV i for lambda_i / 2
    if b.slot_end is not None and t + 1 < b.steps:
        # The same calls as below, compiled into one (uavsim.fusion).
        died, bad = b.slot_end(t)
        action = b.action
        if b.dynamic:
            b.timeline[int(env.now) - 1] = b.rate.sum(axis=1)
        if bad:
            b.check(bad, 0)
        if died:
            depleted(env, b)
        return action
    died = b.sensing_phase(t)
    if b.dynamic:
        b.timeline[int(env.now) - 1] = b.rate.sum(axis=1)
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
            bad, died_moving = b.end_slot(reward, action)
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
        for lane, u in zip(lanes, uavs):
            b.sink.add_event(b.label, (time, b.runs[lane], "depletion", f"uav {u}", "", False))
        b.hook.uavsim_uav_depleted(batch=b, time=time, lanes=lanes, uavs=uavs)
        if b.dynamic:
            dynamics.depleted(b, time, lanes, uavs)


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
