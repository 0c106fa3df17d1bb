"""A trained agent played back without learning: the mobility strategy ``benchmark-frozen`` (a plugin module).

Team Q-learning's table is joint over the fleet, so it cannot be written as one table per region for the
``policy`` strategy. :func:`keep` stores the trained agent under a key; ``benchmark-frozen`` with
``plugin.benchmark-frozen.key`` set to that key plays its greedy policy (``greedy(state)``, ties to the first
action) on every lane, and learns nothing. The agent was trained on one lane: each lane of the evaluation is
given to it as that lane. Only for this process (the key names an object in memory, never a file).
"""

from __future__ import annotations

import numpy as np

from uavsim.plugin.errors import ScenarioError
from uavsim.plugin.protocol import Strategy, hookimpl

NAME = "benchmark-frozen"
#: key -> a trained mobility agent (one lane), kept while a benchmark evaluates it.
TRAINED: dict = {}


def keep(key: str, agent) -> None:
    TRAINED[key] = agent


def forget(key: str) -> None:
    TRAINED.pop(key, None)


class Frozen:
    """Every lane moved by the greedy policy of one trained single-lane agent."""

    def __init__(self, spec, agent) -> None:
        self.spec, self.agent = spec, agent
        self.actions = np.zeros((spec.lanes, spec.uavs), dtype=np.int64)

    def allocate(self, region) -> None:
        pass  # the joint table's states are cells inside the regions, whatever the regions are

    def begin_episode(self, episode, streams, steps) -> None:
        pass

    def act(self, t, state, alive):
        state = np.asarray(state, dtype=np.int64)
        for lane in range(state.shape[0]):
            self.actions[lane] = self.agent.greedy(state[lane:lane + 1])[0]
        return self.actions

    def learn(self, t, state, action, reward, next_state, mask) -> None:
        pass  # played back, not trained

    def greedy(self, state):
        return self.act(0, state, None).copy()


def _factory(params):
    key = params["key"]
    if key not in TRAINED:
        raise ScenarioError("<benchmark>", f"plugin.{NAME}.key", f"no trained agent is kept under {key!r} in this "
                            "process (uavsim benchmark keeps one while it evaluates it)")
    return lambda spec: Frozen(spec, TRAINED[key])


@hookimpl
def uavsim_strategies():
    return [Strategy("mobility", NAME, _factory, "a trained agent kept by uavsim benchmark, played greedily")]


@hookimpl
def uavsim_addparameters(parameters):
    parameters.add(NAME, "key", "str", "", "the key the benchmark kept the trained agent under")
