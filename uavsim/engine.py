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

from uavsim import fusion, interrupt, metrics
from uavsim import events
from uavsim import slotkernels
from uavsim.physics import rng as streams
from uavsim.channelmaps import ChannelMaps
from uavsim.lanestate import AllocationState, Fleet
from uavsim.emergency_centre import Allocation, StrategyError, allocate
from uavsim.protocol import MOBILITY_METHODS, BatchView, Kernel, MobilitySpec, SlotView, read_only
from uavsim.slotkernels import start_rates
from uavsim.physics.ratemap import Radio, RateModel
from uavsim.registry import EXTENSION_POINTS, Situation, StrategyRegistry
from uavsim.io.params import available
from uavsim.io.scenario import ScenarioError, parameters_for
from uavsim.physics.topology import (STAY, Regions, action_tables, default_nodes, draw_fleet, ec_priority, local_cells,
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
        raise ScenarioError(source, "mode", f"mode {mode} is not defined by any plugin {available(sorted(registry.modes))}")
    preset = registry.modes[mode]
    for point in EXTENSION_POINTS:
        if preset[point] not in registry.names(point):
            # A plugin's mode may name a strategy that no loaded plugin offers.
            raise ScenarioError(source, "mode", f"mode {mode} (from plugin {registry.mode_plugin[mode]!r}) names "
                                f"{point} strategy {preset[point]!r}, which no loaded plugin offers "
                                + available(registry.names(point)))
    names = dict(preset)
    for point, name in s["strategies"].items():
        if name is None:
            continue
        if name not in registry.names(point):
            raise ScenarioError(source, f"strategies.{point}",
                                f"no strategy named {name!r} {available(registry.names(point))}")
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
    driver: Any = None  # a uavsim.stepping.Driver: the moves come from outside, slot by slot (None: the strategy's)

    def __post_init__(self) -> None:
        s = self.scenario
        self.label = self.label or self.chosen.label
        self.lanes, self.uavs = len(self.runs), batch_uavs(s)
        self.steps = s["steps"]
        self.move_cost, self.tx_cost = s["energy"]["move_j"], s["energy"]["tx_j"]
        self.available, self.next_state = action_tables(self.world.regions.shape)
        self.mobility_streams = streams.LaneStreams(s["seed"], self.runs, streams.MOBILITY)
        self.allocation_streams = [streams.run_stream(s["seed"], r, streams.ALLOCATION) for r in self.runs]
        lanes, w = self.lanes, self.world
        # The live arrays, packed for the compiled slot kernels; named views for everything else.
        self.F, self.B, self.I = slotkernels.stacks(self.lanes, self.uavs)
        rows = slotkernels.named_views(self.F, self.B, self.I)
        self.fleet = Fleet(lanes, self.uavs, s["uav"]["count"], w.cells, w.energy, rows["energy"], rows["alive"])
        self.centre = AllocationState(lanes, self.uavs, w.nodes, w.priority)
        # The parts' arrays under the names the SimPy processes and BatchView read (the same objects).
        f, c = self.fleet, self.centre
        self.joined, self.failed, self.initial_energy, self.home = f.joined, f.failed, f.initial_energy, f.home
        self.start_state, self.start_energy, self.start_alive = f.start_state, f.start_energy, f.start_alive
        self.nodes, self.priority, self.region, self.relay = c.nodes, c.priority, c.region, c.relay
        self.allocations, self.allocation_count = c.allocations, c.allocation_count
        self.baseline, self.fleet_changes = c.baseline, c.fleet_changes
        self.local = local_cells(w.regions.shape)
        self.channel = ChannelMaps(w, s, self.runs, self.uavs)  # rate maps, relay SNRs, fading
        self.maps = self.channel.maps  # the array the slot kernels read (changed in place only)
        self.dynamic = events.is_dynamic(s)
        if self.dynamic:
            self.timeline = np.zeros((s["episodes"] * s["steps"], lanes))  # sum throughput per slot
        spec = MobilitySpec(self.lanes, self.uavs, self.world.regions.shape, self.available, self.next_state)
        self.agent = self.chosen.mobility(spec) if self.driver is None else self.driver.mobility(spec)
        self.check_agent()
        self.trace = bool(self.hook.uavsim_slot_end.get_hookimpls())
        # The dynamic world: each lane's event stream and disaster model (uavsim.events).
        self.event_streams = events.event_streams(s, self.runs) if self.dynamic else []
        self.disasters = events.disasters(s, self.chosen, w.regions, self.runs) if self.dynamic else []
        self.view = BatchView(self)  # what the hooks see of the batch: read-only
        self.columns = metrics.episode_columns(self.hook)  # episodes.csv columns added by plugins
        self.depleted = self.env.event()
        self.half_slot = partial(self.env.timeout, 0.5)
        self.energy, self.rate, self.prev_rate = rows["energy"], rows["rate"], rows["prev_rate"]
        self.alive, self.moved, self.sent = rows["alive"], rows["moved"], rows["sent"]
        self.is_relay, self.learns, self.flight = rows["is_relay"], rows["learns"], rows["flight"]
        self.state, self.before, self.action = rows["state"], rows["before"], rows["action"]
        self.spectrum = np.zeros(self.lanes, dtype=bool)
        self.slots_75 = metrics.slots_75(self.steps)
        self.reward = self.chosen.reward
        if not callable(self.reward):
            raise self.strategy_error("reward", f"the factory returned a {type(self.reward).__name__}; "
                                      "expected a function (rate, previous, moved) or a uavsim.Kernel")
        # A reward declares its compiled kernel by being a Kernel; any other function runs unfused.
        self.reward_kernel = self.declared("reward", lambda: self.reward if isinstance(self.reward, Kernel) else None)
        self.learn_act = self._learn_then_act
        self.checked_kernel = None  # the mobility kernel and arguments checked last (begin_slots)
        self.slot_end = None  # the fused slot end, set at each episode's start
        # The slot kernels with the arrays they always work on bound once (the arrays change in place).
        self.sensing_phase = partial(slotkernels.sensing_phase, self.maps, self.I, self.B, self.F, self.spectrum,
                                     self.tx_cost, self.slots_75)
        self.end_slot = partial(slotkernels.end_slot, self.I, self.B, self.F, self.available, self.next_state,
                                self.move_cost, self.relay, self.tx_cost, self.spectrum)

    def _learn_then_act(self, t, state, action, reward, next_state, mask, alive):
        self.agent.learn(t, state, action, reward, next_state, mask)
        return self.agent.act(t + 1, next_state, alive)

    # -- the strategies' boundary -------------------------------------------
    def strategy_error(self, point: str, what: str) -> StrategyError:
        return StrategyError(f"{point} strategy {self.chosen.names[point]!r}: {what}")

    def check_agent(self) -> None:
        """Refuse a mobility agent without the methods of :class:`uavsim.protocol.Mobility`."""
        missing = [m for m in MOBILITY_METHODS if not callable(getattr(self.agent, m, None))]
        if missing:
            raise self.strategy_error("mobility", f"the agent ({type(self.agent).__name__}) has no method "
                                      f"{', '.join(missing)}; a mobility agent needs {', '.join(MOBILITY_METHODS)}")
        if getattr(self.agent, "kernel", None) is not None and not callable(self.agent.kernel):
            raise self.strategy_error("mobility", "the agent's 'kernel' is not a method")

    def declared(self, point: str, get):
        """The ``(kernel, fixed_args)`` a strategy declares (see :mod:`uavsim.fusion`), checked, or None."""
        try:
            return fusion.compiled(get())
        except fusion.KernelError as exc:
            raise self.strategy_error(point, str(exc)) from None

    def checked(self, point: str, what: str, value, dtype):
        """``value`` if it is a ``(lanes, uavs)`` array of ``dtype``; else a one-line :class:`StrategyError`."""
        if type(value) is np.ndarray and value.dtype == dtype and value.shape == (self.lanes, self.uavs):
            return value
        got = (f"an array of {value.dtype}, shape {value.shape}" if isinstance(value, np.ndarray)
               else f"a {type(value).__name__}")
        raise self.strategy_error(point, f"{what} returned {got}; expected {np.dtype(dtype).name} "
                                  f"of shape (lanes, uavs) = {(self.lanes, self.uavs)}")

    def begin_slots(self) -> None:
        """At an episode's start: the agent's declared kernel (checked), and the fused slot end if both declare one."""
        kernel = getattr(self.agent, "kernel", None)
        mobility = self.declared("mobility", lambda: None if kernel is None else kernel())
        self.learn_act = Kernel(mobility[0], mobility[1]) if mobility else self._learn_then_act
        self.slot_end = None
        if mobility is None or self.reward_kernel is None:
            return
        if not self.same_as_checked(mobility):
            self.check_kernels(mobility)
        fused = None if self.trace else fusion.fuse(self.reward_kernel, mobility)
        if fused is not None:
            kernel, reward_args, mobility_args = fused
            self.slot_end = partial(kernel, self.maps, self.I, self.B, self.F, self.spectrum, self.tx_cost,
                                    self.slots_75, self.available, self.next_state, self.move_cost, self.relay,
                                    reward_args, mobility_args)

    def same_as_checked(self, mobility) -> bool:
        """Whether the agent binds what was checked last episode: the same arrays, scalars of the same types.

        (Most agents bind the same arrays every episode; numba's typing costs several microseconds an
        argument, a tenth of a short episode.) The checked arrays stay referenced, so their ids stay theirs.
        """
        last = self.checked_kernel
        if last is None or last[0] is not mobility[0] or len(last[1]) != len(mobility[1]):
            return False
        return all(x is y if type(x) is np.ndarray else type(x) is type(y) for x, y in zip(last[1], mobility[1]))

    def check_kernels(self, mobility) -> None:
        """The kernels' results, typed by numba for the engine's arrays: a wrong dtype never reaches the slots."""
        try:
            reward_type = (self.F[slotkernels.RATE], self.F[slotkernels.PREV_RATE], self.B[slotkernels.MOVED])
            fusion.returns_array(self.reward_kernel[0], self.reward_kernel[1] + reward_type, np.float64, "rewards")
        except fusion.KernelError as exc:
            raise self.strategy_error("reward", str(exc)) from None
        try:
            fusion.returns_array(mobility[0], mobility[1] + (0, self.before, self.action, self.rate, self.state,
                                                             self.learns, self.alive), np.int64, "actions")
        except fusion.KernelError as exc:
            raise self.strategy_error("mobility", str(exc)) from None
        self.checked_kernel = mobility

    def check(self, bad: int, deaths: int, action=None) -> int:
        """Refuse a mobility strategy that leaves the region or the actions 0..4; pass the number of deaths on."""
        if bad:
            action = self.action if action is None else action
            outside = action[self.alive & ((action < 0) | (action > STAY))]
            raise self.strategy_error("mobility", f"chose action {int(outside[0])}, outside 0..4 (UP, DOWN, LEFT, "
                                      "RIGHT, STAY)" if outside.size else "chose an action that leaves the region")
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
        self.centre.record(lane, a)
        self.is_relay[lane] = np.arange(self.uavs) == a.relay
        centre = np.array([w.regions.shape[0] // 2, w.regions.shape[1] // 2])
        local = np.where(a.alive[:, None], a.cells - w.regions.origins()[np.maximum(a.region, 0)], centre)
        self.fleet.place(lane, a.cells, state_of(local, w.regions.shape), a.energy_after, a.alive)
        self.channel.allocate(lane, a, self.nodes[lane], self.priority[lane])
        # The UAVs are now where the allocation put them, with what the flight left them.
        self.state[lane] = self.start_state[lane]
        self.energy[lane] = self.start_energy[lane]
        self.alive[lane] = self.start_alive[lane]
        speed = s["dynamics"]["speed"]
        self.I[slotkernels.FLIGHT, lane] = np.ceil(a.hops / speed).astype(np.int64) if speed > 0 and not first else 0
        self.centre.mark_baseline(lane)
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

    def allocate(self) -> list[Allocation]:
        """The emergency centre's first allocation, for every lane, at time 0."""
        out = [self.allocate_lane(lane, 0.0, first=True) for lane in range(self.lanes)]
        self.agent.allocate(self.region.copy())
        return out

    def reset(self) -> None:
        """Every UAV back to its post-allocation cell and energy (SPEC 7), episode sums to 0.

        A UAV that failed stays failed.
        """
        self.state[:] = self.start_state
        self.energy[:] = self.start_energy
        self.alive[:] = self.start_alive & ~self.failed
        slotkernels.clear_episode(self.F, self.B, self.I)


def mission(env: simpy.Environment, b: Batch):
    """Allocate at time 0, then run every episode (and, in a dynamic scenario, its processes)."""
    for lane, model in enumerate(b.disasters):  # the priorities the disaster sets before the first allocation
        b.centre.set_priority(lane, model.priority())
    b.hook.uavsim_allocation(batch=b.view, time=env.now, allocations=b.allocate())
    if b.dynamic:
        events.start(env, b)
    for e in range(b.scenario["episodes"]):
        yield env.process(episode(env, b, e))
    if b.dynamic:
        for lane, run in enumerate(b.runs):
            b.sink.timeline[(b.label, run)] = b.timeline[:, lane].copy()


def episode(env: simpy.Environment, b: Batch, e: int):
    """One episode: reset, the first moves, ``steps`` slots, then the episode's record."""
    b.reset()
    if b.dynamic and e > 0 and b.scenario["dynamics"]["check_every"] == 0:
        events.check_all(b, env.now)  # Algorithm 1: at the start of every episode
    b.agent.begin_episode(e, b.mobility_streams, b.steps)
    b.begin_slots()
    b.hook.uavsim_episode_start(batch=b.view, episode=e)
    coherence = b.scenario["radio"]["coherence_slots"] or b.steps
    b.channel.redraw_fading(b.relay)
    # r(t-1) of the first slot is the rate at the episode's start cell (SPEC 5).
    b.prev_rate[:] = start_rates(b.maps, b.state)
    if b.driver is not None:  # the first moves come from outside (uavsim.stepping)
        yield b.driver.wait(0)
    action = b.checked("mobility", "act()", b.agent.act(0, b.state, b.alive), np.int64)
    b.action[:] = action
    if b.check(*slotkernels.start_slot(b.I, b.B, b.F, action, b.available, b.next_state, b.move_cost,
                                       b.relay, b.tx_cost, b.spectrum), action):
        depleted(env, b)
    # Look for Ctrl-C / SIGTERM about every million UAV-slots (a few ms), so that a long episode stops soon.
    poll = max(1, (1 << 20) // max(1, b.lanes * b.uavs))
    for t in range(b.steps):
        if t and t % coherence == 0:
            b.channel.redraw_fading(b.relay)
        if not t % poll:
            interrupt.check()
        action = yield from slot(env, b, t, action)
    record = metrics.episode_record(b.runs, e, b.F, b.B, b.I, b.start_energy, b.region, b.steps, b.tx_cost,
                                    b.failed)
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
    """One slot of SPEC 6 for every lane at once. Returns the next actions.

    The UAVs have made the slot's moves, and whether each relay serves is known
    (:func:`uavsim.slotkernels.start_slot`). The arrays are updated in place by the
    compiled kernels of :mod:`uavsim.slotkernels`.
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
    reward = b.checked("reward", "the reward", b.reward(b.rate, b.prev_rate, b.moved), np.float64)
    if b.trace:
        slotkernels.add_reward(reward, b.B, b.F)
        b.hook.uavsim_slot_end(batch=b.view, slot=SlotView(env.now, t, *map(read_only, (b.state, action, b.moved, b.sent, b.rate, reward, b.energy, b.alive))))
    if t + 1 < b.steps:
        if b.driver is None:
            action = b.checked("mobility", "act()", b.learn_act(t, b.before, action, reward, b.state, b.learns,
                                                                b.alive), np.int64)
        else:  # learn (the driver keeps the rewards), then wait for the next moves from outside (uavsim.stepping)
            b.agent.learn(t, b.before, action, reward, b.state, b.learns)
            yield b.driver.wait(t + 1)
            action = b.checked("mobility", "act()", b.agent.act(t + 1, b.state, b.alive), np.int64)
        if b.trace:  # the rewards are settled already
            bad, died_moving = slotkernels.start_slot(b.I, b.B, b.F, action, b.available, b.next_state,
                                                b.move_cost, b.relay, b.tx_cost, b.spectrum)
        else:
            bad, died_moving = b.end_slot(reward, action)
        if bad:
            b.check(bad, 0, action)
        died += died_moving
    else:
        if not b.trace:
            slotkernels.add_reward(reward, b.B, b.F)
        b.agent.learn(t, b.before, action, reward, b.state, b.learns)
    if died:
        depleted(env, b)
    return action


def depleted(env: simpy.Environment, b: Batch) -> None:
    """Trigger the batch's depletion event with the UAVs that just died."""
    lanes, uavs = np.nonzero(b.B[slotkernels.DIED])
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
