"""Dynamic scenarios: events, the dynamicity level and re-allocation (docs/model.md#dynamics, Algorithm 1).

A scenario is *dynamic* when it has ``[[events]]``, a ``disaster.model`` or
``dynamics.check_every > 0``. Then, on the batch's SimPy environment:

* :func:`scheduled_events` applies each event at its slot (fixed ``time``, or
  times drawn up front from the run's event stream for a ``rate``);
* :func:`disaster` steps the disaster model every ``disaster.every`` slots and
  sets the lane's region priorities from it;
* :func:`monitor` checks the dynamicity level every ``check_every`` slots
  (with ``check_every = 0`` the episode process checks at every episode start);
* a relay that dies or fails is replaced at once (:func:`replace_relays`).

Events happen at the *start* of their slot, after the previous slot has ended
(they are scheduled with a priority after the slot's own events).

**The dynamicity level** of a lane is computed from what changed since its
last allocation::

    level = w_priority     * TV(p_now, p_then)
          + w_displacement * (|PT_now - PT_then| + |PR_now - PR_then|) / grid diagonal
          + w_fleet        * (UAVs failed, depleted or joined) / UAVs allocated

with ``TV`` the total-variation distance between the normalised priority maps
(half the L1 distance, in [0, 1]; :func:`uavsim.engine.lanestate.total_variation`). Above ``dynamics.tau`` the emergency centre
allocates the lane again, with the strategies in force, from the UAVs'
current positions and energies.
"""

from __future__ import annotations

from functools import partial

import numpy as np
import simpy

from uavsim.plugin.errors import authored
from uavsim.physics import rng as streams
from uavsim.scenario.schema import EVENT_KINDS, Scenario

#: Dynamic events happen an instant after the slot events of the same time: at ``t + INSTANT``.
#: A binary fraction, so ``t + INSTANT`` is exact; no slot event falls between (they are at
#: whole and half slots). The events are logged with their time ``t``.
INSTANT = 2.0 ** -20


def late(env: simpy.Environment, at: float) -> simpy.Event:
    """A timeout that fires at ``at``, after every slot event SimPy processes at that time."""
    return env.timeout(at + INSTANT - env.now)


def dynamicity(b, lane: int) -> float:
    """The dynamicity level of ``lane`` since its last allocation (see the module docstring)."""
    return b.centre.dynamicity(lane, b.scenario.dynamics, b.world.regions.grid)


def reallocate(b, lane: int, time: float) -> None:
    """Allocate ``lane`` again now; the UAVs fly to their new regions (docs/model.md#dynamics)."""
    b.allocate_lane(lane, time)
    b.tell_agent("allocate", b.centre.region.copy())
    b.channel.apply_fading(b.centre.relay, [lane])
    b.slots.forget_transition(lane, b.channel.maps)
    b.kernels.relay_serves()
    b.hook.uavsim_allocation(batch=b.view, time=time, allocations=[b.centre.allocations[lane]])


def check(b, lane: int, time: float, kind: str = "check", details: str = "") -> bool:
    """Log the level of ``lane``; re-allocate if it exceeds ``tau`` (Algorithm 1). Returns whether it did."""
    level = dynamicity(b, lane)
    again = bool(level > b.scenario.dynamics.tau)
    if again:
        reallocate(b, lane, time)
    b.sink.add_event(b.label, (time, b.runs[lane], kind, details, level, again))
    return again


def check_all(b, time: float) -> None:
    for lane in range(b.lanes):
        check(b, lane, time)


def replace_relays(b, time: float, lanes) -> None:
    """A dead relay always triggers the choice of a new relay: allocate those lanes again at once."""
    for lane in sorted(set(int(x) for x in lanes)):
        r = b.centre.relay[lane]
        if r >= 0 and not b.slots.alive[lane, r] and b.candidates(lane).any():
            level = dynamicity(b, lane)
            reallocate(b, lane, time)
            b.sink.add_event(b.label, (time, b.runs[lane], "relay_replaced", f"uav {r}", level, True))


# -- events -------------------------------------------------------------------

def event_times(s: Scenario, runs) -> list[list[tuple[int, int, dict]]]:
    """For every lane, its events as ``(slot, order, event)``: fixed times, and rate events drawn up front."""
    end = s.episodes * s.steps
    out = []
    for run in runs:
        g = streams.run_stream(s.seed, run, streams.EVENT_TIMES)
        mine = []
        for k, ev in enumerate(s.events):
            if "time" in ev:
                mine.append((int(ev.time), k, ev))
            elif ev.rate > 0:
                t = -1
                while True:  # a Bernoulli process: geometric gaps
                    t += int(g.geometric(ev.rate))
                    if t >= end:
                        break
                    mine.append((t, k, ev))
        out.append(sorted(mine, key=lambda x: (x[0], x[1])))
    return out


def scheduled_events(env: simpy.Environment, b, per_lane) -> simpy.events.ProcessGenerator:
    """Apply every lane's events at their slots."""
    merged = sorted((t, lane, k, ev) for lane, evs in enumerate(per_lane) for t, k, ev in evs)
    now = env.now
    for t, lane, _, ev in merged:
        if t > now:
            yield late(env, t)
            now = t
        apply_event(b, lane, now, ev)


def _move_node(b, lane: int, g, ev: dict):
    """``move_pt`` / ``move_pr``: the node moves to ``to``, or to a random ground point."""
    node = ev.kind[-2:]
    l1, l2 = b.world.regions.grid
    to = np.array(ev.to, dtype=float) if "to" in ev else np.array([g.uniform(0, l1), g.uniform(0, l2), 0.0])
    b.centre.move_node(lane, node, to)
    b.channel.refresh_relay(lane, b.centre.relay, b.centre.relay_region(lane), b.centre.nodes[lane])
    return f"{node.upper()} to ({to[0]:g}, {to[1]:g}, {to[2]:g})", False


def _priority(b, lane: int, g, ev: dict):
    b.centre.set_priority(lane, np.array(ev.map, dtype=float))
    return "priority map set", False


def _uav_failure(b, lane: int, g, ev: dict):
    """A UAV fails for good (or none does, when there is none to fail)."""
    who = ev.uav if ev.uav is not None else "random"
    live = b.fleet.live(lane)
    if who == "relay":
        u = int(b.centre.relay[lane])
    elif who == "random":
        u = int(g.choice(live)) if len(live) else -1
    else:
        u = int(who)
    if not b.fleet.can_fail(lane, u):
        return f"uav {u} (none to fail)", False
    b.fleet.fail(lane, u)
    b.centre.fleet_changed(lane)
    relay_lost = u == b.centre.relay[lane]
    b.kernels.relay_serves()
    return f"uav {u}" + (" (the relay)" if relay_lost else ""), relay_lost


def _uav_join(b, lane: int, g, ev: dict):
    u = b.fleet.next_waiting(lane)
    l1, l2 = b.world.regions.grid
    cell = ev.cell or [int(g.integers(l1)), int(g.integers(l2))]
    lo, hi = b.scenario.uav.energy_min, b.scenario.uav.energy_max
    energy = float(ev.energy) if "energy" in ev else float(g.uniform(lo, hi))
    b.fleet.join(lane, u, cell, energy)
    b.centre.fleet_changed(lane)
    return f"uav {u} at ({cell[0]}, {cell[1]}) with {energy:g} J", False


#: What each event kind does, ``(batch, lane, event stream, event) -> (details, relay_lost)``: one handler
#: for every kind of :data:`uavsim.scenario.schema.EVENT_KINDS` (the schema's declaration), no other.
HANDLERS = {"move_pt": _move_node, "move_pr": _move_node, "priority": _priority, "uav_failure": _uav_failure,
            "uav_join": _uav_join}
if set(HANDLERS) != set(EVENT_KINDS):  # a kind declared without a handler (or one handled but never declared)
    raise ImportError(f"uavsim.engine.events handles {sorted(HANDLERS)}, the schema declares {sorted(EVENT_KINDS)}")


def apply_event(b, lane: int, time: float, ev: dict) -> None:
    """Change the world of ``lane`` as ``ev`` says, and log it."""
    kind = ev.kind
    details, relay_lost = HANDLERS[kind](b, lane, b.event_streams[lane], ev)
    # Events change the world; the emergency centre reacts at its next check, or at once to a lost relay.
    b.sink.add_event(b.label, (time, b.runs[lane], kind, details, dynamicity(b, lane), False))
    if relay_lost:
        replace_relays(b, time, [lane])


# -- processes ----------------------------------------------------------------

def disaster(env: simpy.Environment, b, every: int) -> simpy.events.ProcessGenerator:
    """Step every lane's disaster model every ``every`` slots; it sets the region priorities."""
    at = env.now
    while True:
        at += every
        yield late(env, at)
        for lane, model in enumerate(b.disasters):
            b.centre.set_priority(lane, model.step())


def monitor(env: simpy.Environment, b, every: int) -> simpy.events.ProcessGenerator:
    """Check the dynamicity level of every lane every ``every`` slots."""
    at = env.now
    while True:
        at += every
        yield late(env, at)
        check_all(b, at)


def event_streams(s: Scenario, runs) -> list:
    """Each lane's stream of event draws (random UAVs, cells, energies)."""
    return [streams.run_stream(s.seed, r, streams.EVENTS) for r in runs]


def disasters(s: Scenario, chosen, regions, runs) -> list:
    """Each lane's disaster model (none without ``disaster.model``), each drawing from its run's own stream."""
    if s.disaster.model is None:
        return []
    params = s.plugin.table(s.disaster.model).to_dict()  # the keys given, as the factory always received them
    from_plugin = partial(authored, chosen.plugins["disaster"], f"disaster model {s.disaster.model!r}",
                          "factory(params, regions, rng)", chosen.disaster)
    return [from_plugin(params, regions, streams.run_stream(s.seed, r, streams.DISASTER)) for r in runs]


def depleted(b, time: float, lanes, uavs) -> None:
    """Battery depletions in a dynamic scenario count as fleet changes; a dead relay is replaced."""
    for lane in lanes:
        b.centre.fleet_changed(lane)
    replace_relays(b, time, [lane for lane, u in zip(lanes, uavs) if u == b.centre.relay[lane]])


def start(env: simpy.Environment, b) -> None:
    """Start the dynamic processes of a batch (after its first allocation)."""
    s = b.scenario
    if s.events:
        # Drawn from a stream of their own, so random events never shift the other draws.
        env.process(scheduled_events(env, b, event_times(s, b.runs)))
    if s.disaster.model is not None:
        env.process(disaster(env, b, s.disaster.every))
    if s.dynamics.check_every > 0:
        env.process(monitor(env, b, s.dynamics.check_every))
