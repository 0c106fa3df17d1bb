"""``scripted``: lane ``i`` plays the open-loop move sequence ``i`` (digit ``t`` of ``i`` in base 5 is every UAV's
action in slot ``t`` of every episode; Stay where it would leave the region). With ``5 ** T`` lanes in one batch
every sequence of a ``T``-slot episode is played once: a brute force over all mobilities of a deterministic
scenario."""

import numpy as np

from uavsim import STAY, Strategy, hookimpl


class Scripted:
    def __init__(self, spec) -> None:
        self.spec = spec
        self.lane = np.arange(spec.lanes)[:, None]

    def allocate(self, region) -> None:
        pass

    def begin_episode(self, episode, streams, steps) -> None:
        pass

    def act(self, t, state, alive):
        action = np.broadcast_to((self.lane // 5 ** t) % 5, state.shape).astype(np.int64)
        return np.where(self.spec.available[state, action], action, STAY).astype(np.int64)

    def learn(self, t, state, action, reward, next_state, mask) -> None:
        pass


@hookimpl
def uavsim_strategies():
    return [Strategy("mobility", "scripted", lambda params: Scripted, "lane i plays move sequence i (base 5)")]
