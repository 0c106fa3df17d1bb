"""The paper's modes 0-4 as presets of strategy names (docs/model.md#modes, Part-2)."""

from uavsim import hookimpl

_PROPOSED = {
    "primary_region": "best-throughput",
    "sensing_regions": "priority",
    "relay": "max-residual-energy",
    "sensing_allocation": "bipartite",
    "mobility": "q-learning",
    "reward": "rate-change",
}

MODES = {
    0: dict(_PROPOSED),
    1: {**_PROPOSED, "relay": "random", "sensing_allocation": "random"},
    2: {**_PROPOSED, "primary_region": "random", "sensing_regions": "random", "relay": "random",
        "sensing_allocation": "random"},
    3: {**_PROPOSED, "primary_region": "random", "sensing_regions": "random"},
    4: {**_PROPOSED, "mobility": "random-walk"},
}


@hookimpl
def uavsim_modes():
    return {k: dict(v) for k, v in MODES.items()}
