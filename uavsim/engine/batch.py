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
from types import MappingProxyType
from typing import Any, Callable

import numpy as np
import simpy

from uavsim.engine import events, interrupt, metrics
from uavsim.physics import rng as streams
from uavsim.engine.batchview import LiveBatchView
from uavsim.engine.channelmaps import ChannelMaps
from uavsim.engine.lanestate import AllocationState, Fleet, SlotState
from uavsim.engine.observations import BatchObserver
from uavsim.engine.emergency_centre import Allocation, StrategyError, allocate
from uavsim.engine.slotkernels import slot_arrays
from uavsim.engine.slotrunner import SlotRunner
from uavsim.physics.ratemap import Radio, RateModel
from uavsim.plugin.errors import authored
from uavsim.plugin.protocol import MobilitySpec, Situation, SlotView, read_only
from uavsim.plugin.registry import Chosen
from uavsim.scenario.schema import Scenario, is_dynamic, uav_columns
from uavsim.physics.topology import (Regions, action_tables, default_nodes, draw_fleet, ec_priority, local_cells,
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


def build_world(s: Scenario) -> World:
    """Draw the topology from the scenario's seed (docs/model.md#world, #runs)."""
    w = s.world
    grid, split = tuple(w.grid), tuple(w.regions)
    regions = Regions(grid, split)
    g = streams.topology_stream(s.seed)
    nodes = random_nodes(grid, w.h_uav, g) if w.nodes == "random" else default_nodes(grid, w.h_uav)
    for name, at in (("pt", w.pt), ("pr", w.pr), ("ec", w.ec)):
        if at is not None:
            nodes[name] = np.array(at, dtype=float)
    cells, energy = draw_fleet(grid, s.uav.count, (s.uav.energy_min, s.uav.energy_max), g)
    pmap = s.priority.map
    priority = np.array(pmap, dtype=float) if pmap is not None else ec_priority(regions, nodes["ec"], w.h_uav)
    return World(regions, nodes, cells, energy, priority, Radio.from_scenario(s))


#: The most UAVs (lanes x UAVs) one batch holds by default. A slot makes several passes over the
#: batch's per-UAV arrays (about 300 bytes per UAV); beyond about 1,000 UAVs they fall out of the
#: core's L2 cache and a UAV-step costs up to twice as much (1,000 UAVs x 20 runs in one batch: 85 ns,
#: one run per batch: 40 ns). Larger fleets therefore run their runs a few at a time, which never
#: changes the results.
LANE_UAVS = 1024


@dataclass
class Batch:
    """The lanes simulated together: the world, the strategies in force, and the parts of their live state.

    Each part has one concern: ``slots`` the per-UAV arrays of the slots
    (:class:`uavsim.engine.lanestate.SlotState`), ``fleet`` which UAVs each lane has
    (:class:`uavsim.engine.lanestate.Fleet`), ``centre`` the emergency centre's inputs
    and decisions (:class:`uavsim.engine.lanestate.AllocationState`), ``channel`` the
    rate maps and fading (:class:`uavsim.engine.channelmaps.ChannelMaps`), and
    ``kernels`` the slot phases with the strategies' outputs checked
    (:class:`uavsim.engine.slotrunner.SlotRunner`). The hooks see ``view``, never this object.
    """

    scenario: Scenario
    world: World
    chosen: Chosen
    runs: list[int]
    hook: Any  # the plugin manager's hook relay
    sink: Any  # where the metrics plugin puts episode records
    progress: Callable[[int], None] = lambda n: None
    label: str = ""
    env: simpy.Environment = field(default_factory=simpy.Environment)
    first_allocations: dict = field(default_factory=dict)  # see _first_allocation; the session shares one
    driver: Any = None  # a uavsim.engine.stepping.Driver: the moves come from outside, slot by slot (None: the strategy's)

    def __post_init__(self) -> None:
        s, w = self.scenario, self.world
        self.label = self.label or self.chosen.label
        self.lanes, self.uavs = len(self.runs), uav_columns(s)
        self.steps = s.steps
        self.available, self.next_state = action_tables(w.regions.shape)
        self.mobility_streams = streams.LaneStreams(s.seed, self.runs, streams.MOBILITY)
        self.allocation_streams = [streams.run_stream(s.seed, r, streams.ALLOCATION) for r in self.runs]
        self.slots = SlotState(self.lanes, self.uavs)
        self.fleet = Fleet(self.lanes, self.uavs, s.uav.count, w.cells, w.energy, energy=self.slots.energy,
                           alive=self.slots.alive)
        self.centre = AllocationState(self.lanes, self.uavs, w.nodes, w.priority)
        self.channel = ChannelMaps(w, s, self.runs, self.uavs)  # rate maps, relay SNRs, fading
        self.local = local_cells(w.regions.shape)
        self.dynamic = is_dynamic(s)
        if self.dynamic:
            self.timeline = np.zeros((s.episodes * s.steps, self.lanes))  # sum throughput per slot
        spec = MobilitySpec(self.lanes, self.uavs, w.regions.shape, self.available, self.next_state,
                            observer=BatchObserver(self), policies=MappingProxyType(self.chosen.policies or {}),
                            rates=read_only(self.channel.maps))
        self.agent = (authored(self.chosen.plugins["mobility"], f"mobility strategy {self.chosen.names['mobility']!r}",
                               "building the agent", self.chosen.mobility, spec)
                      if self.driver is None else self.driver.mobility(spec))
        self.tx_cost = s.energy.tx_j
        arrays = slot_arrays(F=self.slots.F, B=self.slots.B, I=self.slots.I, spectrum=self.slots.spectrum,
                             maps=self.channel.maps, relay=self.centre.relay, available=self.available,
                             next_state=self.next_state, move_cost=float(s.energy.move_j),
                             tx_cost=float(self.tx_cost), slots_75=int(metrics.slots_75(self.steps)),
                             clamp=s.energy.depletion == "clamps")  # the authors' code: nothing dies
        self.kernels = SlotRunner(self.slots, arrays, self.chosen.names, self.agent, self.chosen.reward,
                                  trace=bool(self.hook.uavsim_slot_end.get_hookimpls()), plugins=self.chosen.plugins)
        # The dynamic world: each lane's event stream and disaster model (uavsim.engine.events).
        self.event_streams = events.event_streams(s, self.runs) if self.dynamic else []
        self.disasters = events.disasters(s, self.chosen, w.regions, self.runs) if self.dynamic else []
        self.view = LiveBatchView(self)  # what the hooks see of the batch (uavsim.plugin.protocol.BatchView)
        self.columns = metrics.episode_columns(self.hook)  # episodes.csv columns added by plugins
        self.depleted = self.env.event()
        self.half_slot = partial(self.env.timeout, 0.5)

    # -- allocation ---------------------------------------------------------
    def cells(self, lane: int) -> np.ndarray:
        """Current cell of every UAV of ``lane``, ``(N, 2)``: in its region, or where it stands without one."""
        region = self.centre.region[lane]
        inside = self.world.regions.origins()[np.maximum(region, 0)] + self.local[self.slots.state[lane]]
        return np.where((region >= 0)[:, None], inside, self.fleet.home[lane])

    def candidates(self, lane: int) -> np.ndarray:
        """UAVs of ``lane`` that can take a task: joined, not failed, alive or waiting for a task."""
        return self.fleet.candidates(lane, self.centre.region[lane])

    def allocate_lane(self, lane: int, time: float, first: bool = False) -> Allocation:
        """The emergency centre (re-)allocates ``lane`` from its current positions and energies
        (docs/model.md#emergency-centre, #dynamics)."""
        w, s = self.world, self.scenario
        fleet, c, nodes = self.fleet, self.centre, self.centre.nodes[lane]
        c.allocation_count[lane] += 1
        sit = Situation(
            region_centres=w.regions.centres(), region_shape=w.regions.shape, priority=c.priority[lane].copy(),
            positions=fleet.home[lane].copy() if first else self.cells(lane),
            energy=fleet.initial_energy.copy() if first else fleet.energy[lane].copy(),
            alive=fleet.joined[lane].copy() if first else self.candidates(lane),
            pt=nodes["pt"], pr=nodes["pr"], ec=nodes["ec"], h_uav=w.radio.h_uav,
            flight_cost=s.energy.flight_j, rng=self.allocation_streams[lane],
            current_region=None if first else c.region[lane].copy(),
            rates=RateModel(w.radio, *(nodes[k].copy() for k in ("pt", "pr", "ec"))),
        )
        a = self._first_allocation(sit) if first else allocate(sit, self.chosen)
        c.record(lane, a)
        self.slots.is_relay[lane] = np.arange(self.uavs) == a.relay
        centre = np.array([w.regions.shape[0] // 2, w.regions.shape[1] // 2])
        local = np.where(a.alive[:, None], a.cells - w.regions.origins()[np.maximum(a.region, 0)], centre)
        fleet.place(lane, a.cells, state_of(local, w.regions.shape), a.energy_after, a.alive)
        self.channel.allocate(lane, a, nodes, c.priority[lane])
        speed = s.dynamics.speed
        self.slots.place(lane, fleet, np.ceil(a.hops / speed).astype(np.int64) if speed > 0 and not first else 0)
        c.mark_baseline(lane)
        u = np.flatnonzero(fleet.joined[lane])
        self.sink.add_allocations(self.label, time, self.runs[lane], uav=u, is_relay=u == a.relay, region=a.region[u],
                                  failed=fleet.failed[lane, u], energy=a.energy_after[u], hops=a.hops[u])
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

    def allocate(self) -> list[Allocation]:
        """The emergency centre's first allocation, for every lane, at time 0."""
        out = [self.allocate_lane(lane, 0.0, first=True) for lane in range(self.lanes)]
        self.tell_agent("allocate", self.centre.region.copy())
        return out

    def tell_agent(self, method: str, *args) -> None:
        """The mobility agent's ``allocate`` or ``begin_episode``: a plugin's code, blamed on it if it raises."""
        authored(self.chosen.plugins["mobility"], f"mobility strategy {self.chosen.names['mobility']!r}",
                 f"{method}()", getattr(self.agent, method), *args)

    def reset(self) -> None:
        """Every UAV back to its post-allocation cell and energy (docs/model.md#runs), episode sums to 0."""
        self.slots.reset(self.fleet)


def mission(env: simpy.Environment, b: Batch):
    """Allocate at time 0, then run every episode (and, in a dynamic scenario, its processes)."""
    for lane, model in enumerate(b.disasters):  # the priorities the disaster sets before the first allocation
        b.centre.set_priority(lane, model.priority())
    b.hook.uavsim_allocation(batch=b.view, time=env.now, allocations=b.allocate())
    if b.dynamic:
        events.start(env, b)
    for e in range(b.scenario.episodes):
        yield env.process(episode(env, b, e))
    if b.dynamic:
        for lane, run in enumerate(b.runs):
            b.sink.timeline[(b.label, run)] = b.timeline[:, lane].copy()


def episode(env: simpy.Environment, b: Batch, e: int):
    """One episode: reset, the first moves, ``steps`` slots, then the episode's record."""
    k, slots = b.kernels, b.slots
    b.reset()
    if b.dynamic and e > 0 and b.scenario.dynamics.check_every == 0:
        events.check_all(b, env.now)  # Algorithm 1: at the start of every episode
    b.fleet.begin_episode()
    b.tell_agent("begin_episode", e, b.mobility_streams, b.steps)
    k.begin_episode()
    b.hook.uavsim_episode_start(batch=b.view, episode=e)
    coherence = b.scenario.radio.coherence_slots or b.steps
    b.channel.redraw_fading(b.centre.relay)
    slots.start_rates(b.channel.maps)  # r(t-1) of the first slot (docs/model.md#learning)
    if b.driver is not None:  # the first moves come from outside (uavsim.engine.stepping)
        yield b.driver.wait(0)
    action = k.first_actions()
    if k.start(action):
        depleted(env, b)
    # Look for Ctrl-C / SIGTERM about every million UAV-slots (a few ms), so that a long episode stops soon.
    poll = max(1, (1 << 20) // max(1, b.lanes * b.uavs))
    for t in range(b.steps):
        if t and t % coherence == 0:
            b.channel.redraw_fading(b.centre.relay)
        if not t % poll:
            interrupt.check()
        action = yield from slot(env, b, t, action)
    record = metrics.episode_record(b.runs, e, slots.rows, energy_start=b.fleet.episode_energy, region=b.centre.region,
                                    steps=b.steps, tx_cost=b.tx_cost, failed=b.fleet.failed,
                                    rules=b.scenario.metrics.to_dict())
    try:
        extra = [metrics.column_values(name, fn(record, b.view), b.lanes, b.uavs) for name, fn in b.columns.items()]
    except ValueError as exc:
        raise StrategyError(str(exc)) from None
    b.sink.add(b.label, record, extra)
    b.hook.uavsim_episode_end(batch=b.view, episode=e, record=record)
    b.progress(b.lanes)
    interrupt.check()
    if b.driver is not None:  # let the driver see the episode's end before the next one resets the UAVs
        yield b.driver.wait(None)


def slot(env: simpy.Environment, b: Batch, t: int, action):
    """One slot (docs/model.md#time) for every lane at once. Returns the next actions.

    The UAVs have made the slot's moves, and whether each relay serves is known
    (:meth:`uavsim.engine.slotrunner.SlotRunner.start`). The arrays are updated in place
    by the compiled kernels of :mod:`uavsim.engine.slotkernels`.
    """
    k, slots = b.kernels, b.slots
    yield b.half_slot()  # first half: PT -> relay -> PR, where the relay serves

    yield b.half_slot()  # second half: sensing UAVs in turn, UAV i for lambda_i / 2
    if k.fused is not None and t + 1 < b.steps:
        # The same calls as below, compiled into one (uavsim.engine.fusion).
        died = k.fused_end(t)
        if b.dynamic:
            b.timeline[int(env.now) - 1] = slots.rate.sum(axis=1)
        if died:
            depleted(env, b)
        return slots.action
    died = k.sensing_phase(t)
    if b.dynamic:
        b.timeline[int(env.now) - 1] = slots.rate.sum(axis=1)
    # End of the slot: rewards, learning, and each UAV's next action and move.
    reward = k.rewards()
    if k.trace:
        k.settle(reward)
        seen = dict(state=slots.state, action=action, moved=slots.moved, sent=slots.sent, rate=slots.rate,
                    reward=reward, energy=slots.energy, alive=slots.alive)
        b.hook.uavsim_slot_end(batch=b.view, slot=SlotView(time=env.now, slot=t,
                                                           **{k: read_only(v) for k, v in seen.items()}))
    if t + 1 < b.steps:
        if b.driver is not None:  # the next moves come from outside (uavsim.engine.stepping): wait for them
            yield b.driver.wait(t + 1, reward)
        action = k.next_actions(t, action, reward)
        died += k.end(reward, action)
    else:
        k.last_learning(t, action, reward)
    if died:
        depleted(env, b)
    return action


def depleted(env: simpy.Environment, b: Batch) -> None:
    """Trigger the batch's depletion event with the UAVs that just died."""
    lanes, uavs = b.slots.just_died()
    b.depleted.succeed((env.now, lanes, uavs))
    b.depleted = env.event()


def battery(env: simpy.Environment, b: Batch):
    """Battery depletion as events: forward each one to ``uavsim_uav_depleted``."""
    while True:
        time, lanes, uavs = yield b.depleted
        for lane, u in zip(lanes, uavs):
            b.sink.add_event(b.label, (time, b.runs[lane], "depletion", f"uav {u}", "", False))
        b.hook.uavsim_uav_depleted(batch=b.view, time=time, lanes=lanes, uavs=uavs)
        if b.dynamic:
            events.depleted(b, time, lanes, uavs)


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
