"""Policy objects that misbehave, one per way (for the tests of ``plugin-policy``): each is blamed in one line."""

import sys

import numpy as np

from uavsim import Policy, hookimpl


def _n(obs):
    return len(obs["observation"])


BAD = {
    "floats": lambda obs: np.full(_n(obs), 1.0),
    "bools": lambda obs: np.ones(_n(obs), dtype=bool),
    "wrong-shape": lambda obs: np.zeros((_n(obs), 2), dtype=np.int64),
    "none": lambda obs: None,
    "ninety-nine": lambda obs: np.full(_n(obs), 99),
    "minus-one": lambda obs: np.r_[np.full(_n(obs) - 1, 4), -1],
    "raises": lambda obs: {}["weights"],
    "exits": lambda obs: sys.exit(3),
    "a-list": lambda obs: [4] * _n(obs),  # not bad: a list of integers is taken
}


@hookimpl
def uavsim_policies():
    return [Policy(name, act) for name, act in BAD.items()]
