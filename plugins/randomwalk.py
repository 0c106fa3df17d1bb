"""Random walk: every slot a uniformly random available action, Stay included (mode 4's "predefined random path")."""

from __future__ import annotations

import numba
import numpy as np

from uavsim import STAY, Kernel, Strategy, hookimpl

from .qlearning import pick


@numba.njit(cache=True, nogil=True)
def walk(available, state, u, t, out):
    lanes, uavs = state.shape
    for i in range(lanes):
        for n in range(uavs):
            out[i, n] = pick(available[state[i, n]], u[i, t, n])
    return out


@numba.njit(cache=True, nogil=True)
def walk_next(available, u, out, t, state, action, reward, next_state, mask, alive):
    """The fast path of ``learn`` (nothing) then ``act(t + 1, next_state)``."""
    return walk(available, next_state, u, t + 1, out)


class RandomWalk:
    def __init__(self, spec) -> None:
        self.spec = spec
        self.actions = np.zeros((spec.lanes, spec.uavs), dtype=np.int64)
        self.u = None

    def allocate(self, region) -> None:
        pass

    def begin_episode(self, episode, streams, steps) -> None:
        self.u = streams.uniform(steps, self.spec.uavs, out=self.u)

    def kernel(self) -> Kernel:
        """The per-slot fast path (uavsim.plugin.protocol.Mobility.kernel), its fixed arguments bound for this episode."""
        return Kernel(walk_next, (self.spec.available, self.u, self.actions))

    def act(self, t, state, alive):
        return walk(self.spec.available, state, self.u, t, self.actions)

    def learn(self, t, state, action, reward, next_state, mask) -> None:
        pass  # a predefined path learns nothing

    def greedy(self, state):
        return np.full(np.shape(state), STAY)


@hookimpl
def uavsim_strategies():
    return [Strategy("mobility", "random-walk", lambda p: RandomWalk,
                     "uniformly random available action every slot, no learning")]
