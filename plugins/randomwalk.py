"""Random walk: every slot a uniformly random available action, Stay included (mode 4's "predefined random path")."""

from __future__ import annotations

import numpy as np

from uavsim import Strategy, hookimpl

from .qlearning import pick


class RandomWalk:
    def __init__(self, spec) -> None:
        self.spec = spec

    def allocate(self, region) -> None:
        pass

    def begin_episode(self, episode, streams, steps) -> None:
        self.u = streams.uniform(steps, self.spec.uavs)

    def act(self, t, state, alive):
        return pick(self.spec.available[state], self.u[:, t])

    def learn(self, t, state, action, reward, next_state, mask) -> None:
        pass  # a predefined path learns nothing

    def greedy(self, state):
        return np.full(state.shape, 4)


@hookimpl
def uavsim_strategies():
    return [Strategy("mobility", "random-walk", lambda p: RandomWalk,
                     "uniformly random available action every slot, no learning")]
