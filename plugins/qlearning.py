"""Tabular Q-learning at every UAV (eq:policy, eq:Qupdate, eq:epsgreedy), batched over lanes.

One Q-table per UAV per lane, ``(lanes, uavs, states, 5)``, zero at the start
of each run and kept from episode to episode. Unavailable actions (leaving the
region) are never chosen and left out of ``max_a' Q(s', a')``. Ties between
equal Q-values break uniformly at random (SPEC 5).
"""

from __future__ import annotations

import numpy as np

from uavsim import Strategy, hookimpl


def pick(candidates: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Index of a uniformly chosen true entry along the last axis, using uniforms ``u`` in [0, 1)."""
    count = candidates.sum(axis=-1)
    k = np.minimum((u * count).astype(np.int64), count - 1)
    return np.argmax(np.cumsum(candidates, axis=-1) > k[..., None], axis=-1)


class QLearning:
    """epsilon-greedy tabular Q-learning for a batch of lanes."""

    def __init__(self, spec, alpha: float, gamma: float, epsilon: float) -> None:
        self.spec, self.alpha, self.gamma, self.epsilon = spec, alpha, gamma, epsilon
        self.q = np.zeros((spec.lanes, spec.uavs, spec.available.shape[0], 5))
        self.lane = np.arange(spec.lanes)[:, None]
        self.uav = np.arange(spec.uavs)[None, :]

    def allocate(self, region) -> None:
        self.region = region

    def begin_episode(self, episode, streams, steps) -> None:
        # One draw per lane per episode: [explore?, which action], for every slot and UAV.
        self.u = streams.uniform(steps, self.spec.uavs, 2)

    def _greedy_set(self, state):
        q = self.q[self.lane, self.uav, state]
        avail = self.spec.available[state]
        best = np.max(np.where(avail, q, -np.inf), axis=-1, keepdims=True)
        return avail & (q == best), avail

    def act(self, t, state, alive):
        u = self.u[:, t]
        greedy, avail = self._greedy_set(state)
        explore = (u[..., 0] < self.epsilon)[..., None]
        return pick(np.where(explore, avail, greedy), u[..., 1])

    def learn(self, t, state, action, reward, next_state, mask):
        nq = self.q[self.lane, self.uav, next_state]
        best_next = np.max(np.where(self.spec.available[next_state], nq, -np.inf), axis=-1)
        old = self.q[self.lane, self.uav, state, action]
        new = (1.0 - self.alpha) * old + self.alpha * (reward + self.gamma * best_next)
        self.q[self.lane, self.uav, state, action] = np.where(mask, new, old)

    def greedy(self, state):
        """The greedy action in ``state``, first index among ties (deterministic, for analysis)."""
        greedy, _ = self._greedy_set(state)
        return np.argmax(greedy, axis=-1)


def make(params):
    return lambda spec: QLearning(spec, params["alpha"], params["gamma"], params["epsilon"])


@hookimpl
def uavsim_strategies():
    return [Strategy("mobility", "q-learning", make,
                     "epsilon-greedy tabular Q-learning per UAV (alpha, gamma, epsilon from [learning])")]
