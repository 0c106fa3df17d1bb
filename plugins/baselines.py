"""Mobility baselines that learn nothing: a constant action, and a greedy climb of the rate map.

``constant-up``, ``constant-down``, ``constant-left``, ``constant-right``, ``constant-stay``: every UAV
takes that action every slot where it stays inside its region, and Stay where it would leave it (so
``constant-up`` runs to its region's top edge and waits there). Five names rather than one strategy with
a parameter: each is then a strategy of its own in ``uavsim plugins``, in a mode table and in
``manifest.json`` (which records a mobility by name), so that five baselines compared side by side
never need their parameters read to be told apart.

``hill-climb``: every slot each UAV moves to the neighbouring cell of its region (Up, Down, Left, Right)
with the highest own rate, if that rate is higher than the rate where it is, else it stays; ties go to
the lowest action index (Up, Down, Left, Right). "Higher" means higher by more than the relative
tolerance of the ``rate-change`` reward (1e-12), the rule by which a move "raised the rate". The rates are
the ones the slots read (``MobilitySpec.rates``: eq:R_PU for the relay under the current fading draw,
eq:R_SE for sensing UAVs): it knows the channel a learning agent only sees through its rewards. On a map
with a single maximum and no other local maximum it reaches the best cell in as many slots as the
Manhattan distance to it; elsewhere it stops at a local maximum.

Both have a compiled kernel (the engine's fused path) and ``greedy`` (the policy the best-cell analysis
follows, :mod:`uavsim.paper.bestcell`).
"""

from __future__ import annotations

import numba
import numpy as np

from uavsim import STAY, Kernel, Strategy, hookimpl

from .reward import RELATIVE_TOLERANCE

#: The constant strategies: name -> action (0 UP, 1 DOWN, 2 LEFT, 3 RIGHT, 4 STAY).
CONSTANT = {"constant-up": 0, "constant-down": 1, "constant-left": 2, "constant-right": 3, "constant-stay": STAY}
#: The climb's moves, in the order ties are broken.
MOVES = 4


@numba.njit(cache=True, nogil=True)
def constant(available, action, state, out):
    """``action`` where it stays in the region, Stay elsewhere, for every UAV of every lane."""
    lanes, uavs = state.shape
    for i in range(lanes):
        for n in range(uavs):
            out[i, n] = action if available[state[i, n], action] else STAY
    return out


@numba.njit(cache=True, nogil=True)
def constant_next(available, action, out, t, state, chosen, reward, next_state, mask, alive):
    """The fast path of ``learn`` (nothing) then ``act(t + 1, next_state)``."""
    return constant(available, action, next_state, out)


@numba.njit(cache=True, nogil=True)
def climb(rates, available, moves, tol, state, out):
    """The climb's action for every UAV of every lane: the best neighbour if its rate is higher, else Stay."""
    lanes, uavs = state.shape
    for i in range(lanes):
        for n in range(uavs):
            s = state[i, n]
            best, choice = rates[i, n, s], STAY
            for a in range(MOVES):
                if available[s, a]:
                    r = rates[i, n, moves[s, a]]
                    if r - best > tol * max(abs(r), abs(best)):
                        best, choice = r, a
            out[i, n] = choice
    return out


@numba.njit(cache=True, nogil=True)
def climb_next(rates, available, moves, tol, out, t, state, chosen, reward, next_state, mask, alive):
    """The fast path of ``learn`` (nothing) then ``act(t + 1, next_state)``."""
    return climb(rates, available, moves, tol, next_state, out)


class Constant:
    """Every UAV takes one action every slot (Stay where it would leave its region)."""

    def __init__(self, spec, action: int) -> None:
        self.spec = spec
        self.action = int(action)
        self.actions = np.full((spec.lanes, spec.uavs), STAY, dtype=np.int64)

    def allocate(self, region) -> None:
        pass

    def begin_episode(self, episode, streams, steps) -> None:
        pass

    def kernel(self) -> Kernel:
        return Kernel(constant_next, (self.spec.available, self.action, self.actions))

    def act(self, t, state, alive):
        return constant(self.spec.available, self.action, np.asarray(state, dtype=np.int64), self.actions)

    def learn(self, t, state, action, reward, next_state, mask) -> None:
        pass  # a fixed path learns nothing

    def greedy(self, state):
        return constant(self.spec.available, self.action, np.asarray(state, dtype=np.int64),
                        np.empty(np.shape(state), dtype=np.int64))


class HillClimb:
    """Every slot, each UAV to its best neighbouring cell if that cell's rate is higher (see the module doc)."""

    def __init__(self, spec) -> None:
        if spec.rates is None:
            raise ValueError("hill-climb needs the batch's rate maps (MobilitySpec.rates)")
        self.spec = spec
        self.actions = np.full((spec.lanes, spec.uavs), STAY, dtype=np.int64)

    def _args(self):
        s = self.spec
        return (s.rates, s.available, s.next_state, RELATIVE_TOLERANCE)

    def allocate(self, region) -> None:
        pass  # the rates it reads are the batch's, new after every allocation

    def begin_episode(self, episode, streams, steps) -> None:
        pass

    def kernel(self) -> Kernel:
        return Kernel(climb_next, (*self._args(), self.actions))

    def act(self, t, state, alive):
        return climb(*self._args(), np.asarray(state, dtype=np.int64), self.actions)

    def learn(self, t, state, action, reward, next_state, mask) -> None:
        pass  # it reads the map, it learns nothing

    def greedy(self, state):
        return climb(*self._args(), np.asarray(state, dtype=np.int64), np.empty(np.shape(state), dtype=np.int64))


def _constant(action: int):
    return lambda params: lambda spec: Constant(spec, action)


@hookimpl
def uavsim_strategies():
    def doc(name: str, a: int) -> str:
        if a == STAY:
            return "every UAV hovers where it arrived (Stay every slot), no learning"
        return f"every slot {name.split('-')[1]} where it stays in the region (else stay), no learning"

    return [*(Strategy("mobility", name, _constant(a), doc(name, a)) for name, a in CONSTANT.items()),
            Strategy("mobility", "hill-climb", lambda params: HillClimb,
                     "every slot to the neighbouring cell with the highest own rate if higher than here, else stay "
                     "(ties to Up, Down, Left, Right); reads the rate map, no learning")]
