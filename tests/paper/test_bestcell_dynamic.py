"""The best-cell bound where the rate maps change within an episode: every slot's maps, summed.

Checked against the rates of every cell recorded slot by slot, against a brute force over every move sequence of
a tiny dynamic scenario, and against the closed form ``T * sum_i max_s map_i(s)`` of a static one.
"""

import numpy as np

import uavsim
from uavsim.paper.bestcell import BoundObserver, SlotBoundObserver, best_cell_bound, maps_hold_through_episodes
from uavsim.plugin.protocol import hookimpl
from uavsim.viz.figures import per_episode

#: 2 UAVs on a 4x4 grid of four 2x2-cell regions; the receiver jumps twice within the first episode.
TINY = {"runs": 2, "episodes": 2, "steps": 3, "world": {"grid": 4, "regions": 4}, "uav": {"count": 2},
        "dynamics": {"check_every": 0, "tau": 0.05},
        "events": [{"kind": "move_pr", "time": 1, "to": [0.0, 0.0, 0.0]},
                   {"kind": "move_pr", "time": 2, "to": [4.0, 0.5, 0.0]}]}


class Recorder:
    """Every slot's maps and which UAVs have a task, copied at the slot's end."""

    def __init__(self):
        self.slots = []

    @hookimpl
    def uavsim_slot_end(self, batch, slot):
        self.slots.append((batch.label, slot.slot, np.array(batch.maps), np.array(batch.region),
                           np.array(batch.joined), np.array(batch.failed)))


def by_hand(slots, lanes, episodes, steps):
    """``sum_t sum_i max_s`` with a loop over every cell of every UAV: ``(lanes, episodes)``."""
    out = np.zeros((lanes, episodes))
    for k, (_, t, maps, region, joined, failed) in enumerate(slots):
        e = k // steps
        for lane in range(lanes):
            for u in range(maps.shape[1]):
                if region[lane, u] >= 0 and joined[lane, u] and not failed[lane, u]:
                    out[lane, e] += max(maps[lane, u, s] for s in range(maps.shape[2]))
    return out


def test_the_dynamic_bound_is_every_slots_best_rates_summed():
    """Fading drawn every slot and a receiver that moves: the bound is the by-hand sum of each slot's best rates,
    and those best rates change within an episode (so a bound from one map per episode would be another number)."""
    s = {**TINY, "radio": {"coherence_slots": 1}}
    sess = uavsim.open_session(s, modes=[0])
    assert not maps_hold_through_episodes(sess.scenario)
    bound = best_cell_bound(sess, [0])
    rec = Recorder()
    sess.pm.register(rec, name="test-recorder")
    res = uavsim.compare(session=sess, modes=[0])
    (label,) = res.labels
    np.testing.assert_allclose(bound[label], by_hand(rec.slots, 2, 2, 3), rtol=1e-12)
    per_slot = [m.max(axis=2)[0].sum() for _, _, m, *_ in rec.slots[:3]]
    assert len(set(np.round(per_slot, 9))) > 1
    assert (per_episode(res, label, "throughput") <= bound[label] * (1 + 1e-12)).all()


def test_no_move_sequence_beats_the_dynamic_bound():
    """Brute force: every open-loop move sequence of a 3-slot episode (5^3 lanes, no fading: the lanes differ only
    in their moves, so the best lane is the best mobility). None earns more than the bound, which is the same on
    every lane (the allocations here never depend on the moves)."""
    lanes = 5 ** 3
    s = {**TINY, "runs": lanes, "radio": {"fading": "none"}, "strategies": {"mobility": "scripted"}}
    sess = uavsim.open_session(s, plugins=["scripted_moves"], modes=[0])
    bound = best_cell_bound(sess, [0])
    res = uavsim.compare(session=sess, modes=[0])
    (label,) = res.labels
    b = bound[label]
    assert (b == b[:1]).all()
    got = res.column("throughput", label)  # (runs, episodes, uavs)
    best = got.max(axis=0).sum(axis=1)  # the best sequence of each UAV, each episode
    assert (best <= b[0] * (1 + 1e-12)).all()
    assert (best > 0.9 * b[0]).all()  # the bound is not loose by more than the few slots a move costs here


def test_on_a_static_scenario_the_slot_sum_is_T_times_the_best_rates():
    s = {"runs": 2, "episodes": 2, "steps": 7, "world": {"grid": 12, "regions": 9}}
    sess = uavsim.open_session(s, modes=[0, 4])
    assert maps_hold_through_episodes(sess.scenario)
    slots, closed = SlotBoundObserver(), BoundObserver(7)
    sess.pm.register(slots, name="test-slot-bound")
    sess.pm.register(closed, name="test-closed-bound")
    res = uavsim.compare(session=sess, modes=[0, 4])
    for label in res.labels:
        np.testing.assert_allclose(slots.array(label), closed.array(label), rtol=1e-12)
    np.testing.assert_allclose(best_cell_bound(sess, [0, 4])["0"], closed.array("0"), rtol=1e-12)
