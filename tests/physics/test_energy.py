"""Energy (docs/model.md#energy, #metrics) and the slot physics of :mod:`uavsim.engine.slotkernels`
(docs/model.md#energy, #time).

Expected values are worked by hand in the comments.
"""

from __future__ import annotations

import numpy as np
import pytest

from uavsim.physics.energy import consumption_rate, flight_energy, hops, lifetime, residual_energy
from uavsim.engine import slotkernels
import uavsim
from uavsim import load
from uavsim.physics.topology import STAY, action_tables

UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3


# --------------------------------------------------------------------------- flights

def test_hops_manhattan():
    # |2-5| + |7-3| = 3 + 4 = 7
    assert hops([2, 7], [5, 3]) == 7
    # to (1,1): (0,0) -> 2, (3,4) -> 2 + 3 = 5, (1,1) -> 0
    np.testing.assert_array_equal(hops(np.array([[0, 0], [3, 4], [1, 1]]), np.array([1, 1])), [2, 5, 0])
    # pairwise (..., 2) against (..., 2): (0,0)-(4,13) = 17, (26,26)-(4,13) = 22 + 13 = 35
    np.testing.assert_array_equal(hops(np.array([[0, 0], [26, 26]]), np.array([[4, 13], [4, 13]])), [17, 35])
    # not Euclidean: (0,0)-(3,4) is 7 hops, not 5
    assert hops([0, 0], [3, 4]) == 7


def test_flight_and_residual_energy():
    # Psi_flight = 10 J per hop: 7 hops -> 70 J
    assert flight_energy(7, 10.0) == pytest.approx(70.0)
    np.testing.assert_allclose(flight_energy(np.array([0, 1, 35]), 10.0), [0.0, 10.0, 350.0])
    # 4500 J - 7 * 10 J = 4430 J
    assert residual_energy(4500.0, 7, 10.0) == pytest.approx(4430.0)
    # weight matrix of eq:searchsecondary: energies (2,1) against hops (2,3)
    #   [4000 - 10*[1, 2, 3]], [4100 - 10*[0, 5, 9]]
    w = residual_energy(np.array([[4000.0], [4100.0]]), np.array([[1, 2, 3], [0, 5, 9]]), 10.0)
    np.testing.assert_allclose(w, [[3990, 3980, 3970], [4100, 4050, 4010]])
    # flights may drive the residual negative: 30 J, 5 hops -> -20 J (the controller kills such UAVs)
    assert residual_energy(30.0, 5, 10.0) == pytest.approx(-20.0)


def test_energy_defaults_of_the_model():
    e = load({}).energy
    # docs/model.md#energy: Psi_flight 10 J/hop, Psi_move 1 J, psi_tx 0.5 J
    assert (e.flight_j, e.move_j, e.tx_j) == (10.0, 1.0, 0.5)


# --------------------------------------------------------------------------- metrics

def test_consumption_rate():
    # (4500 - 4200) J / 450 slots = 2/3 J per slot
    assert consumption_rate(4500.0, 4200.0, 450) == pytest.approx(2 / 3, rel=1e-14)
    # T = 600 -> floor(0.75 T) = 450; hovering and sending only: 0.5 J per slot
    assert consumption_rate(4500.0, 4500.0 - 0.5 * 450, 450) == pytest.approx(0.5, rel=1e-14)
    # element-wise; no slot to measure over -> 0
    np.testing.assert_allclose(consumption_rate(np.array([100.0, 50.0]), np.array([90.0, 50.0]), 4), [2.5, 0.0])
    np.testing.assert_array_equal(consumption_rate(np.array([100.0, 50.0]), np.array([90.0, 40.0]), 0), [0.0, 0.0])


def test_lifetime():
    # transmissions + floor(energy_end / psi_tx): 600 + floor(1000.3 / 0.5) = 600 + floor(2000.6) = 2600
    assert lifetime(600, 1000.3, 0.5) == 2600
    # 10 + floor(1.0 / 0.5) = 12; 10 + floor(0.4 / 0.5) = 10; empty battery: just the transmissions
    np.testing.assert_array_equal(lifetime(np.array([10, 10, 7]), np.array([1.0, 0.4, 0.0]), 0.5), [12, 10, 7])
    # psi_tx 0.3: 0 + floor(1.0 / 0.3) = floor(3.33) = 3
    assert lifetime(0, 1.0, 0.3) == 3
    assert np.asarray(lifetime(np.array([1]), np.array([2.0]), 0.5)).dtype.kind == "i"


# --------------------------------------------------------------------------- fleet: the slot physics
#
# uavsim.engine.slotkernels keeps a batch's per-UAV arrays in three stacks (floats F, bools B, ints I) that its
# compiled kernels update in place. The small adapter below is the only place these tests touch that
# layout.

class Lanes:
    """A batch's arrays ``(lanes, uavs)`` in fleet's stacks, with named views."""

    def __init__(self, state, energy, alive=None, is_relay=None):
        state = np.asarray(state, dtype=np.int64)
        packed = slotkernels.stacks(*state.shape)
        self.F, self.B, self.I = packed["F"], packed["B"], packed["I"]
        self.I[slotkernels.STATE] = state
        self.F[slotkernels.ENERGY] = energy
        self.B[slotkernels.ALIVE] = True if alive is None else alive
        if is_relay is not None:
            self.B[slotkernels.IS_RELAY] = is_relay

    state = property(lambda self: self.I[slotkernels.STATE].copy())
    energy = property(lambda self: self.F[slotkernels.ENERGY].copy())
    alive = property(lambda self: self.B[slotkernels.ALIVE].copy())
    moved = property(lambda self: self.B[slotkernels.MOVED].copy())
    died = property(lambda self: self.B[slotkernels.DIED].copy())
    sent = property(lambda self: self.B[slotkernels.SENT].copy())
    rate = property(lambda self: self.F[slotkernels.RATE].copy())

    def arrays(self, maps=None, relay=None, available=None, next_state=None, move_cost=0.0, tx_cost=0.0,
               slots_75=10**9, spectrum=None, clamp=False):
        """The kernels' bundle of these stacks, with the given tables and costs."""
        lanes, uavs = self.I.shape[1:]
        return slotkernels.slot_arrays(
            F=self.F, B=self.B, I=self.I, spectrum=np.zeros(lanes, dtype=bool) if spectrum is None else spectrum,
            maps=np.zeros((lanes, uavs, 1)) if maps is None else np.asarray(maps, dtype=float),
            relay=np.full(lanes, -1, dtype=np.int64) if relay is None else np.asarray(relay, dtype=np.int64),
            available=np.ones((1, 5), dtype=bool) if available is None else available,
            next_state=np.zeros((1, 5), dtype=np.int64) if next_state is None else next_state,
            move_cost=float(move_cost), tx_cost=float(tx_cost), slots_75=int(slots_75), clamp=bool(clamp))

    def move(self, action, next_state, cost, available=None):
        if available is None:
            available = np.ones(next_state.shape, dtype=bool)
        S = self.arrays(available=available, next_state=next_state, move_cost=cost)
        return slotkernels.move(S, np.asarray(action, dtype=np.int64))

    def send(self, maps, relay, tx_cost, t=0, slots_75=10**9):
        """Both half-slots: the relay serves PT -> PR, then the sensing UAVs send."""
        spectrum = np.zeros(len(relay), dtype=bool)
        S = self.arrays(maps=maps, relay=relay, tx_cost=tx_cost, slots_75=slots_75, spectrum=spectrum)
        slotkernels.relay_phase(S)
        deaths = slotkernels.sensing_phase(S, t)
        return spectrum, deaths


@pytest.fixture(scope="module")
def tables3():
    # 3x3 region: state s = lx*3 + ly; the centre (1,1) is state 4.
    return action_tables((3, 3))


def test_move_costs_psi_move(tables3):
    avail, nxt = tables3
    f = Lanes([[4, 4, 4, 4]], [[10.0, 10.0, 10.0, 10.0]])
    bad, deaths = f.move([[UP, DOWN, LEFT, RIGHT]], nxt, 1.0, avail)
    # from (1,1): Up (1,2) = 5, Down (1,0) = 3, Left (0,1) = 1, Right (2,1) = 7
    np.testing.assert_array_equal(f.state, [[5, 3, 1, 7]])
    # each move costs Psi_move = 1 J: 10 -> 9
    np.testing.assert_allclose(f.energy, [[9.0, 9.0, 9.0, 9.0]])
    assert f.alive.all() and f.moved.all() and not f.died.any()
    assert (bad, deaths) == (0, 0)


def test_stay_costs_nothing(tables3):
    avail, nxt = tables3
    f = Lanes([[4, 0]], [[10.0, 0.0]])
    f.move([[STAY, STAY]], nxt, 1.0, avail)
    # Stay: same cell, same energy, even with an empty battery; nobody dies of staying
    np.testing.assert_array_equal(f.state, [[4, 0]])
    np.testing.assert_allclose(f.energy, [[10.0, 0.0]])
    assert f.alive.all() and not f.moved.any() and not f.died.any()


def test_uav_that_cannot_pay_dies_and_does_not_move(tables3):
    avail, nxt = tables3
    # Psi_move = 1 J: 0.5 J cannot pay; exactly 1.0 J can (ends at 0, not below 0); 1.5 J can
    f = Lanes([[4, 4, 4]], [[0.5, 1.0, 1.5]])
    bad, deaths = f.move([[RIGHT, RIGHT, RIGHT]], nxt, 1.0, avail)
    np.testing.assert_array_equal(f.state, [[4, 7, 7]])
    np.testing.assert_allclose(f.energy, [[0.5, 0.0, 0.5]])
    np.testing.assert_array_equal(f.alive, [[False, True, True]])
    np.testing.assert_array_equal(f.moved, [[False, True, True]])
    np.testing.assert_array_equal(f.died, [[True, False, False]])
    assert deaths == 1


def test_dead_uav_neither_moves_nor_pays_nor_dies_again(tables3):
    avail, nxt = tables3
    f = Lanes([[4]], [[5.0]], alive=[[False]])
    f.move([[UP]], nxt, 1.0, avail)
    assert f.state[0, 0] == 4 and f.energy[0, 0] == 5.0
    assert not f.alive[0, 0] and not f.moved[0, 0] and not f.died[0, 0]


def test_move_paper_cost_and_lanes(tables3):
    avail, nxt = tables3
    # Psi_move = 10 J (the paper's value), two lanes of two UAVs
    f = Lanes([[0, 8], [5, 6]], [[25.0, 9.0], [10.0, 100.0]])
    f.move([[UP, DOWN], [LEFT, STAY]], nxt, 10.0, avail)
    # lane 0: (0,0) Up -> (0,1) = 1, 25 -> 15; (2,2) Down with 9 J < 10 J -> dies at 8
    # lane 1: (1,2) Left -> (0,2) = 2, exactly 10 J -> 0 J, alive; (2,0) stays: 6, 100 J
    np.testing.assert_array_equal(f.state, [[1, 8], [2, 6]])
    np.testing.assert_allclose(f.energy, [[15.0, 9.0], [0.0, 100.0]])
    np.testing.assert_array_equal(f.died, [[False, True], [False, False]])


def test_move_reports_actions_that_leave_the_region(tables3):
    avail, nxt = tables3
    # (0,0) Left and (0,0) Down leave the 3x3 region: counted as faulty, not carried out
    f = Lanes([[0, 0, 4]], [[10.0, 10.0, 10.0]])
    bad, _ = f.move([[LEFT, DOWN, UP]], nxt, 1.0, avail)
    assert bad == 2
    np.testing.assert_array_equal(f.state, [[0, 0, 5]])


def test_send_relay_and_sensing(tables3):
    # one lane, UAV 0 relays; maps (1, 3, S=4)
    maps = np.array([[[0.1, 0.2, 0.3, 0.4], [1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0]]])
    f = Lanes([[2, 1, 3]], [[10.0, 0.5, 0.49]], is_relay=[[True, False, False]])
    spectrum, deaths = f.send(maps, [0], 0.5)
    # relay alive with 10 J >= 0.5 J serves; UAV 1 has exactly 0.5 J and sends; UAV 2 (0.49 J) must
    # send but cannot pay: it dies, sends nothing, rate 0, energy untouched
    assert spectrum.tolist() == [True]
    np.testing.assert_array_equal(f.sent, [[True, True, False]])
    np.testing.assert_allclose(f.rate, [[0.3, 2.0, 0.0]])  # each map at the UAV's cell
    np.testing.assert_allclose(f.energy, [[9.5, 0.0, 0.49]])
    np.testing.assert_array_equal(f.alive, [[True, True, False]])
    assert deaths == 1


def test_no_spectrum_without_a_serving_relay():
    # the relay (UAV 1) has 0.2 J: it cannot serve, dies; the primary network grants no spectrum,
    # so the sensing UAV sends nothing (rate 0), pays nothing and stays alive (docs/model.md#channel)
    maps = np.array([[[1.0, 2.0], [3.0, 4.0]]])
    f = Lanes([[0, 1]], [[10.0, 0.2]], is_relay=[[False, True]])
    spectrum, deaths = f.send(maps, [1], 0.5)
    assert spectrum.tolist() == [False]
    np.testing.assert_array_equal(f.sent, [[False, False]])
    np.testing.assert_allclose(f.rate, [[0.0, 0.0]])
    np.testing.assert_allclose(f.energy, [[10.0, 0.2]])
    np.testing.assert_array_equal(f.alive, [[True, False]])
    # a dead relay the next slot: still no spectrum, nobody else dies
    spectrum, deaths = f.send(maps, [1], 0.5)
    assert spectrum.tolist() == [False] and deaths == 0 and f.alive[0, 0]


def test_energy_over_a_sequence_of_slots(tables3):
    # A lone relay, Psi_move 1 J, psi_tx 0.5 J, 3.2 J to start: slot 1 moves (2.2) and sends (1.7),
    # slot 2 stays and sends (1.2), slot 3 moves (0.2) and must send but cannot pay: dies.
    # Slot 4: dead, stays dead where it is.
    avail, nxt = tables3
    maps = np.arange(9, dtype=float)[None, None, :]
    f = Lanes([[4]], [[3.2]], is_relay=[[True]])
    sent = []
    for act in (UP, STAY, DOWN, LEFT):
        f.move([[act]], nxt, 1.0, avail)
        f.send(maps, [0], 0.5)
        sent.append(bool(f.sent[0, 0]))
    assert sent == [True, True, False, False]
    assert f.energy[0, 0] == pytest.approx(0.2)
    assert not f.alive[0, 0]
    assert f.state[0, 0] == 4  # up to (1,2), stay, down back to (1,1); the last move never happened


def test_start_rates():
    maps = np.array([[[0.1, 0.2, 0.3, 0.4], [1.0, 2.0, 3.0, 4.0]]])
    np.testing.assert_allclose(slotkernels.start_rates(maps, np.array([[2, 1]])), [[0.3, 2.0]])


# --------------------------------------------------------------------------- through the engine

def test_engine_energy_accounting():
    # With no deaths, every joule is a move (1 J) or a transmission (0.5 J):
    # energy_end = energy_start - moves - 0.5 * transmissions, lifetime = tx + floor(energy_end / 0.5).
    res = uavsim.simulate({"runs": 2, "episodes": 2, "steps": 40, "world": {"grid": 12, "regions": 9}})
    e0, e1 = res.column("energy_start"), res.column("energy_end")
    moves, tx = res.column("moves"), res.column("transmissions")
    np.testing.assert_allclose(e1, e0 - 1.0 * moves - 0.5 * tx, rtol=0, atol=1e-9)
    assert np.all(tx == 40)  # everyone alive and served: one transmission per slot
    np.testing.assert_array_equal(res.column("lifetime"), tx + np.floor(e1 / 0.5))
    # consumption over the first floor(0.75 * 40) = 30 slots
    np.testing.assert_allclose(res.column("consumption_rate"), (e0 - res.column("energy_75")) / 30, atol=1e-12)


def test_engine_batteries_run_out():
    # 20 J each, free flights: at most 20 / 0.5 = 40 transmissions per episode and never negative energy.
    res = uavsim.simulate({"runs": 2, "episodes": 2, "steps": 80, "world": {"grid": 12, "regions": 9},
                           "uav": {"energy_min": 20.0, "energy_max": 20.0}, "energy": {"flight_j": 0.0}})
    e0, e1 = res.column("energy_start"), res.column("energy_end")
    moves, tx = res.column("moves"), res.column("transmissions")
    np.testing.assert_allclose(e0, 20.0)
    assert np.all(e1 >= 0.0)
    assert np.all(tx <= 40) and np.all(tx < 80)
    np.testing.assert_allclose(e1, e0 - 1.0 * moves - 0.5 * tx, rtol=0, atol=1e-9)
    # a battery that cannot pay psi_tx is empty for good: lifetime adds nothing after death
    np.testing.assert_array_equal(res.column("lifetime"), tx + np.floor(e1 / 0.5))
