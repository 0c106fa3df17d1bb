"""The UAVs of a batch of lanes, and what happens to them in one slot (docs/model.md#energy, #time).

Every array is ``(lanes, uavs)``. The functions here are the physics of a slot
on those arrays, compiled with numba (cached on disk) because they run once
per slot for every lane: they update the batch's arrays in place. The SimPy
processes in :mod:`uavsim.engine.batch` decide when they happen.
"""

from __future__ import annotations

import numba
import numpy as np
from numba.core import types
from numba.experimental import structref

from uavsim.physics.topology import STAY
from uavsim.plugin.protocol import MobilitySpec, SlotView  # noqa: F401  (importable from here, where they used to live)

jit = numba.njit(cache=True, nogil=True)


# The batch's per-UAV arrays, declared once. They are packed into three stacks,
# always in the order floats F, bools B, ints I, one row per array ``(lanes, uavs)``;
# the kernels take them inside one :class:`SlotArrays` with the batch's tables and costs.
# What each row is at an episode's start (docs/model.md#runs): "start" the post-allocation
# value (cell, energy, liveness), "zero" an episode sum or flag cleared, "slot"
# set by the slot kernels before it is read.
LAYOUT = {
    "F": (("energy", "start"), ("rate", "slot"), ("prev_rate", "slot"), ("throughput", "zero"), ("reward", "zero"),
          ("energy_75", "zero"), ("energy_min", "slot")),
    "B": (("alive", "start"), ("was_alive", "slot"), ("moved", "slot"), ("died", "zero"), ("sent", "slot"),
          ("learns", "slot"), ("is_relay", "slot")),
    # action: the actions the slot starts with; flight: slots left flying to a new region.
    # min_slot: the episode's first slot after which the energy was lowest (energy_min), docs/model.md#metrics.
    "I": (("state", "start"), ("before", "slot"), ("action", "slot"), ("moves", "zero"), ("transmissions", "zero"),
          ("flight", "zero"), ("min_slot", "slot")),
}
DTYPES = {"F": np.float64, "B": np.bool_, "I": np.int64}
ROW = {name: k for rows in LAYOUT.values() for k, (name, _) in enumerate(rows)}
#: The rows each stack clears at an episode's start: a slice when they are adjacent (a view, no copy).
ZEROED = {stack: [k for k, (_, start) in enumerate(rows) if start == "zero"] for stack, rows in LAYOUT.items()}
ZEROED = {s: slice(k[0], k[-1] + 1) if k == list(range(k[0], k[-1] + 1)) else k for s, k in ZEROED.items() if k}
# Module-level integers: numba freezes them into the kernels as constants.
ENERGY, RATE, PREV_RATE, THROUGHPUT, REWARD, ENERGY_75, ENERGY_MIN = (ROW[n] for n, _ in LAYOUT["F"])
ALIVE, WAS_ALIVE, MOVED, DIED, SENT, LEARNS, IS_RELAY = (ROW[n] for n, _ in LAYOUT["B"])
STATE, BEFORE, ACTION, MOVES, TRANSMISSIONS, FLIGHT, MIN_SLOT = (ROW[n] for n, _ in LAYOUT["I"])


@structref.register
class SlotArraysType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class SlotArrays(structref.StructRefProxy):
    """Everything the slot kernels read and change, bound once per batch: their one argument list.

    Every kernel takes this bundle first, then only what changes from call to call (the slot's
    actions or rewards, the slot ``t``). The arrays are changed in place, never replaced, so the
    bundle made at a batch's start (:func:`slot_arrays`) stays true. A numba structref: a
    kernel reads its fields by name, and numba passes it to a kernel as fast as one array
    (a NamedTuple of the same arrays costs a few microseconds a call to type, measured: more
    than a slot of a small fleet). Python reads the arrays where they live
    (:class:`uavsim.engine.lanestate.SlotState`), not through this proxy.
    """


#: The bundle's fields, in the order numba stores them: name -> what it holds.
FIELDS = {
    "F": "the float stack, rows as LAYOUT['F'] names them, each (lanes, uavs)",
    "B": "the bool stack",
    "I": "the int stack",
    "spectrum": "(lanes,) bool: whether the lane's relay serves in the current slot",
    "maps": "(lanes, uavs, cells) each UAV's rate at each cell of its region",
    "relay": "(lanes,) int: each lane's relay, -1 without one",
    "available": "(cells, 5) bool: which actions stay inside the region",
    "next_state": "(cells, 5) int: the cell each action leads to",
    "move_cost": "Psi_move, J (float)",
    "tx_cost": "psi_tx, J (float)",
    "slots_75": "the slot after which the energy is kept, docs/model.md#metrics (int)",
    "clamp": "energy.depletion = \"clamps\" (the authors' code): nothing dies of an empty battery (bool)",
}
structref.define_proxy(SlotArrays, SlotArraysType, list(FIELDS))


@jit
def _new_slot_arrays(*fields):
    return SlotArrays(*fields)


def slot_arrays(**fields) -> SlotArrays:
    """The bundle of :data:`FIELDS`, given by name (the arrays themselves, never copies)."""
    if set(fields) != set(FIELDS):
        raise TypeError(f"slot_arrays() needs exactly {', '.join(FIELDS)}; got {', '.join(fields)}")
    return _new_slot_arrays(*(fields[name] for name in FIELDS))


def stacks(lanes: int, uavs: int) -> dict:
    """Zeroed stacks for a batch, ``{"F": ..., "B": ..., "I": ...}``, as :data:`LAYOUT` declares them."""
    return {s: np.zeros((len(rows), lanes, uavs), dtype=DTYPES[s]) for s, rows in LAYOUT.items()}


def named_views(packed: dict) -> dict:
    """Every row of the stacks ``packed`` (as :func:`stacks` makes them) by its name: ``{"energy": F[ENERGY], ...}``."""
    return {name: packed[s][k] for s, rows in LAYOUT.items() for k, (name, _) in enumerate(rows)}


def clear_episode(packed: dict) -> None:
    """Clear the rows :data:`LAYOUT` marks "zero" (the episode's sums and flags) of the stacks ``packed``."""
    for stack, rows in ZEROED.items():
        packed[stack][rows] = 0


@jit
def move(S, action):
    """Apply the RL actions in place: the moves a slot starts with.

    A move costs ``Psi_move``; a UAV that cannot pay dies where it is (docs/model.md#energy).
    With ``S.clamp`` (``energy.depletion = "clamps"``, the authors' code) nothing
    dies: the move is made and paid, the energy may go below 0.
    Records the states and liveness before the move. Returns ``(bad, deaths)``:
    the number of live UAVs whose action would leave their region (a faulty
    mobility strategy), and of UAVs that died.
    """
    # The fields read once, into locals: the loop then never reloads them through the struct.
    F, B, I, available, next_state, move_cost = S.F, S.B, S.I, S.available, S.next_state, S.move_cost
    clamp = S.clamp
    bad = 0
    deaths = 0
    lanes, uavs = action.shape
    for i in range(lanes):
        for u in range(uavs):
            s = I[STATE, i, u]
            a = action[i, u]
            I[BEFORE, i, u] = s
            B[WAS_ALIVE, i, u] = B[ALIVE, i, u]
            B[MOVED, i, u] = False
            if not B[ALIVE, i, u] or I[FLIGHT, i, u] > 0:
                continue
            if a < 0 or a > STAY or not available[s, a]:
                bad += 1
                continue
            if a == STAY:
                continue
            if clamp or F[ENERGY, i, u] - move_cost >= 0:
                I[STATE, i, u] = next_state[s, a]
                F[ENERGY, i, u] -= move_cost
                B[MOVED, i, u] = True
                I[MOVES, i, u] += 1
            else:
                B[ALIVE, i, u] = False
                B[DIED, i, u] = True
                deaths += 1
    return bad, deaths


@jit
def relay_phase(S):
    """First half-slot: does each lane's relay serve PT -> PR (alive and able to pay ``psi_tx``)?

    Without a serving relay (none, dead, or still flying to its region) the
    primary network grants no spectrum (docs/model.md#channel). Known once the slot's moves
    are made, so it is decided with them. With ``S.clamp`` energy never stops the relay.
    """
    F, B, I, relay, spectrum, tx_cost, clamp = S.F, S.B, S.I, S.relay, S.spectrum, S.tx_cost, S.clamp
    for i in range(relay.shape[0]):
        r = relay[i]
        spectrum[i] = r >= 0 and B[ALIVE, i, r] and I[FLIGHT, i, r] == 0 and (clamp or F[ENERGY, i, r] - tx_cost >= 0)


@jit
def sensing_phase(S, t):
    """Second half-slot and the slot's end: transmissions, their energy, each UAV's rate ``r_i(t)``.

    The relay sent if it served; a sensing UAV sends when its lane has spectrum
    and it can pay ``psi_tx``. A UAV that had to send but could not pay dies
    (docs/model.md#energy). A UAV flying to a new region neither sends nor learns; its
    flight is one slot shorter afterwards. A UAV learns from the slot if it
    was alive before and after it.
    Adds the slot to the episode's throughput and transmissions, keeps the
    energy after slot ``floor(0.75 T)``, and the lowest energy after a slot with the first
    slot it was reached in (docs/model.md#metrics). Returns the number of deaths.

    With ``S.clamp`` (the authors' code) a UAV always sends: a transmission
    takes ``psi_tx`` from a positive energy and leaves a non-positive one at
    0, and ``moved`` becomes their energy test: the slot took more than
    ``move_cost`` (a move made at an empty battery then counts as a stay).
    """
    F, B, I, maps, spectrum, tx_cost, slots_75 = S.F, S.B, S.I, S.maps, S.spectrum, S.tx_cost, S.slots_75
    move_cost, clamp = S.move_cost, S.clamp
    deaths = 0
    lanes, uavs = spectrum.shape[0], maps.shape[1]
    for i in range(lanes):
        for u in range(uavs):
            B[DIED, i, u] = False
            flying = I[FLIGHT, i, u] > 0
            must = B[ALIVE, i, u] and not flying and (B[IS_RELAY, i, u] or spectrum[i])
            ok = must and (clamp or F[ENERGY, i, u] - tx_cost >= 0)
            if must and not ok:
                B[ALIVE, i, u] = False
                B[DIED, i, u] = True
                deaths += 1
            B[SENT, i, u] = ok
            if ok and clamp:
                before = F[ENERGY, i, u] + (move_cost if B[MOVED, i, u] else 0.0)
                F[ENERGY, i, u] = F[ENERGY, i, u] - tx_cost if F[ENERGY, i, u] > 0 else 0.0
                B[MOVED, i, u] = before - F[ENERGY, i, u] > move_cost
            elif ok:
                F[ENERGY, i, u] -= tx_cost
            if ok:
                F[RATE, i, u] = maps[i, u, I[STATE, i, u]]
                I[TRANSMISSIONS, i, u] += 1
            else:
                F[RATE, i, u] = 0.0
            F[THROUGHPUT, i, u] += F[RATE, i, u]
            B[LEARNS, i, u] = B[WAS_ALIVE, i, u] and B[ALIVE, i, u] and not flying
            if flying:
                I[FLIGHT, i, u] -= 1
            if t + 1 == slots_75:
                F[ENERGY_75, i, u] = F[ENERGY, i, u]
            if t == 0 or F[ENERGY, i, u] < F[ENERGY_MIN, i, u]:
                F[ENERGY_MIN, i, u] = F[ENERGY, i, u]
                I[MIN_SLOT, i, u] = t
    return deaths


@jit
def add_reward(S, reward):
    """Zero the rewards of UAVs that did not learn, add them to the episode's sum; ``r(t-1) <- r(t)``."""
    F, B = S.F, S.B
    lanes, uavs = reward.shape
    for i in range(lanes):
        for u in range(uavs):
            if not B[LEARNS, i, u]:
                reward[i, u] = 0.0
            F[REWARD, i, u] += reward[i, u]
            F[PREV_RATE, i, u] = F[RATE, i, u]


@jit
def start_slot(S, action):
    """A slot's start: the moves (:func:`move`), then whether each relay can serve (:func:`relay_phase`)."""
    result = move(S, action)
    relay_phase(S)
    return result


@jit
def end_slot(S, reward, action):
    """The slot's end (docs/model.md#time): settle the rewards (:func:`add_reward`), then start the next slot."""
    add_reward(S, reward)
    return start_slot(S, action)


@jit
def reward_inputs(S):
    """What a reward kernel (a :class:`uavsim.plugin.protocol.Kernel`) receives after its fixed arguments:
    ``(rate, previous, moved)``, the arrays ``(lanes, uavs)`` of the slot just sent."""
    return S.F[RATE], S.F[PREV_RATE], S.B[MOVED]


@jit
def mobility_inputs(S, t, action, reward):
    """What learn-then-act receives after its fixed arguments (:class:`uavsim.plugin.protocol.Kernel`):
    ``(t, state, action, reward, next_state, mask, alive)`` of slot ``t``, ``action`` and ``reward`` its own.

    The unfused path calls the same function in Python (``mobility_inputs.py_func``, with the
    :class:`uavsim.engine.lanestate.SlotState` for ``S``), so the protocol's order is written here only.
    """
    return t, S.I[BEFORE], action, reward, S.I[STATE], S.B[LEARNS], S.B[ALIVE]


def start_rates(maps, state) -> np.ndarray:
    """Each UAV's rate at its current cell, as if it sent: ``r(t-1)`` of an episode's first slot."""
    return np.take_along_axis(maps, state[..., None], axis=2)[..., 0]
