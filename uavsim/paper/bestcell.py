"""Does each UAV's greedy policy lead to the best cell of its region? (beyond the paper)

At the end of every episode, :class:`BestCellObserver` follows each UAV's
greedy policy (``agent.greedy``, ties to the lowest action index) from its
post-allocation start cell and compares where it comes to rest with the
brute-force best cell of its region: the argmax of the UAV's rate map (for the
relay, with this episode's fading draw). It also records the throughput gap

    gap_i = 1 - (sum_t r_i(t)) / (T * max_s map_i(s)),

the share of the best-cell bound a UAV missed in the episode (by moving,
exploring, starting away from the best cell or dying).

:func:`best_cell_bound` is the bound ``compare`` prints beside each mode: every UAV with a task at its region's
best cell in every slot. Where the rate maps hold through an episode it is ``T * sum_i max_s map_i(s)``; where they
change within one (events, a disaster model, re-allocations, fading draws shorter than an episode) it is the sum over
the slots of that slot's maps, ``sum_t sum_i max_s map_i(t, s)`` (:class:`SlotBoundObserver`).
"""

from __future__ import annotations

import numpy as np

from uavsim.plugin.hookspec import hookimpl
from uavsim.physics.topology import STAY
from uavsim.scenario.schema import Scenario, is_dynamic

#: Rates within this relative tolerance of the maximum count as the best cell (ties).
TIE_RTOL = 1e-12


def follow_greedy(greedy, next_state: np.ndarray, start) -> tuple[np.ndarray, np.ndarray]:
    """Follow ``greedy(state) -> action`` from ``start`` ``(lanes, uavs)`` for at most S steps.

    A walk stops when the policy says Stay (it *settles* there) or when its next
    state was visited before (a cycle: it never comes to rest). With S states a
    walk cannot take more than S steps without one of the two. Returns the
    state where each walk stopped and whether it settled, both ``(lanes, uavs)``.
    """
    state = np.array(start, dtype=np.int64)
    n_states = next_state.shape[0]
    li, ui = np.indices(state.shape)
    visited = np.zeros(state.shape + (n_states,), dtype=bool)
    visited[li, ui, state] = True
    active = np.ones(state.shape, dtype=bool)
    settled = np.zeros(state.shape, dtype=bool)
    for _ in range(n_states):
        if not active.any():
            break
        action = np.asarray(greedy(state), dtype=np.int64)
        stays = active & (action == STAY)
        settled |= stays
        active &= ~stays
        nxt = next_state[state, action]
        active &= ~visited[li, ui, nxt]  # a repeat ends the walk where it is
        state = np.where(active, nxt, state)
        visited[li, ui, state] |= active
    return state, settled


def best_cell_check(greedy, next_state, start, maps) -> dict[str, np.ndarray]:
    """Greedy walk vs brute force for every UAV of every lane; ``maps`` is ``(lanes, uavs, S)``."""
    final, settled = follow_greedy(greedy, next_state, start)
    li, ui = np.indices(final.shape)
    best = maps.max(axis=2)
    at = maps[li, ui, final]
    reached = settled & (at >= best * (1.0 - TIE_RTOL))
    return {"final": final, "settled": settled, "reached": reached, "best_rate": best, "final_rate": at}


class BestCellObserver:
    """An observer plugin: per (mode, run, episode), the greedy check and the throughput gap per UAV."""

    FIELDS = ("reached", "settled", "best_rate", "final_rate", "start_rate", "worst_rate", "ties", "gap")

    def __init__(self) -> None:
        self.data: dict[tuple[str, int, int], dict[str, np.ndarray]] = {}

    @hookimpl
    def uavsim_episode_end(self, batch, episode, record):
        maps = batch.maps
        out = best_cell_check(batch.greedy, batch.next_state, batch.start_state, maps)
        li, ui = np.indices(batch.start_state.shape)
        out["start_rate"] = maps[li, ui, batch.start_state]
        out["worst_rate"] = maps.min(axis=2)
        out["ties"] = (maps >= out["best_rate"][..., None] * (1.0 - TIE_RTOL)).sum(axis=2)
        bound = batch.steps * out["best_rate"]
        out["gap"] = 1.0 - np.divide(record.throughput, bound, out=np.ones_like(bound), where=bound > 0)
        for lane, run in enumerate(batch.runs):
            self.data[(batch.label, int(run), int(episode))] = {k: np.array(out[k][lane]) for k in self.FIELDS}

    def array(self, label: str, name: str) -> np.ndarray:
        """``(runs, episodes, uavs)`` of one field for mode ``label``."""
        keys = [k for k in self.data if k[0] == label]
        runs = sorted({k[1] for k in keys})
        eps = sorted({k[2] for k in keys})
        uavs = len(self.data[keys[0]][name])
        out = np.empty((len(runs), len(eps), uavs), dtype=float)
        for k in keys:
            out[runs.index(k[1]), eps.index(k[2])] = self.data[k][name]
        return out


# -- the best-cell bound: every UAV at its region's best cell from slot 0 ------------------------------------------

class BoundObserver:
    """An observer plugin: per (mode, run, episode), ``steps`` times the sum over the UAVs of their best rates,
    ``T * sum_i max_s map_i(s)``, from the rate maps in force at the episode's end."""

    def __init__(self, steps: int) -> None:
        self.steps = steps
        self.data: dict[tuple[str, int, int], float] = {}

    @hookimpl
    def uavsim_episode_end(self, batch, episode, record):
        best = batch.maps.max(axis=2).sum(axis=1) if batch.maps.shape[2] else np.zeros(batch.lanes)
        for lane, run in enumerate(batch.runs):
            self.data[(batch.label, int(run), int(episode))] = self.steps * float(best[lane])

    def array(self, label: str) -> np.ndarray:
        """``(runs, episodes)`` of mode ``label``'s bounds."""
        keys = sorted(k for k in self.data if k[0] == label)
        runs, eps = sorted({k[1] for k in keys}), sorted({k[2] for k in keys})
        out = np.empty((len(runs), len(eps)))
        for k in keys:
            out[runs.index(k[1]), eps.index(k[2])] = self.data[k]
        return out


def maps_hold_through_episodes(s: Scenario) -> bool:
    """Whether every rate map stays as it is through an episode: no events, disaster or re-allocation (a static
    scenario), and one fading draw per episode (``radio.coherence_slots`` 0 or at least ``steps``)."""
    k = s.radio.coherence_slots
    return not is_dynamic(s) and (k == 0 or k >= s.steps)


class SlotBoundObserver:
    """An observer plugin: per (mode, run, episode), ``sum_t sum_i max_s map_i(t, s)`` over the UAVs ``i`` with a
    task in slot ``t`` (a region, joined and not failed), from the maps each slot read its rates from.

    The maps are read at every slot's end (``uavsim_slot_end``), where they are those the slot's rates came from:
    events, fading draws and re-allocations of a slot happen before its sensing half (docs/model.md#dynamics).
    A UAV counts whether or not it could send (flying to a new region, out of energy, no serving relay): the sum
    is the throughput of every UAV standing at its best cell of the moment with nothing lost, so no mobility
    reaches more on the same allocations.
    """

    def __init__(self) -> None:
        self.data: dict[tuple[str, int, int], float] = {}
        self.running: dict[int, np.ndarray] = {}  # id(batch view) -> the episode's sum so far, (lanes,)

    @hookimpl
    def uavsim_episode_start(self, batch, episode):
        self.running[id(batch)] = np.zeros(batch.lanes)

    @hookimpl
    def uavsim_slot_end(self, batch, slot):
        maps = batch.maps
        if not maps.shape[2]:
            return
        tasked = (batch.region >= 0) & batch.joined & ~batch.failed
        self.running[id(batch)] += np.where(tasked, maps.max(axis=2), 0.0).sum(axis=1)

    @hookimpl
    def uavsim_episode_end(self, batch, episode, record):
        total = self.running.pop(id(batch))
        for lane, run in enumerate(batch.runs):
            self.data[(batch.label, int(run), int(episode))] = float(total[lane])

    array = BoundObserver.array


def best_cell_bound(sess, modes) -> dict[str, np.ndarray]:
    """Per mode label, ``(runs, episodes)`` of the sum throughput the mode's allocations would give with every UAV
    at its region's best cell in every slot and nothing lost (no flight, no exploration, no energy running out).

    Where the maps hold through an episode (:func:`maps_hold_through_episodes`) it is ``T * sum_i max_s map_i(s)``,
    as :class:`BestCellObserver` bounds each UAV. There the allocation is made once per run, before any move, and
    the fading draws come from their own stream, one per episode: the maps do not depend on the moves, and the run
    is simulated again for them with one slot per episode (the modes' allocations and draws are the same; only
    ``T`` is the scenario's).

    Elsewhere the runs are simulated again in full and every slot's maps summed (:class:`SlotBoundObserver`):
    ``sum_t sum_i max_s map_i(t, s)``. It bounds the mode's own runs; where the emergency centre re-allocates
    from the UAVs' positions mid-episode (a ``check_every`` of slots, a lost relay) another mobility may be
    given other allocations, and so another bound.
    """
    from uavsim.api import Session, compare
    from uavsim.plugin.manager import build_registry, make_plugin_manager
    from uavsim.scenario.schema import apply_overrides

    s = sess.scenario
    pm = make_plugin_manager(sess.plugins)  # its own plugins: the compare's manifest names only its own
    registry = build_registry(pm)
    if maps_hold_through_episodes(s):
        shadow = Session(apply_overrides(s, {"steps": 1}, registry=registry), sess.source, pm, registry,
                         list(sess.plugins))
        bound = BoundObserver(s.steps)
    else:
        shadow = Session(s, sess.source, pm, registry, list(sess.plugins))
        bound = SlotBoundObserver()
    pm.register(bound, name="uavsim.bestcell.bound")
    res = compare(session=shadow, modes=modes)
    return {label: bound.array(label) for label in res.labels}
