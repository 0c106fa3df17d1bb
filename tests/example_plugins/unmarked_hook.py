"""A plugin whose ``uavsim_modes`` lacks ``@hookimpl``: pluggy would skip it without a word."""
import uavsim


def uavsim_modes():
    return {12: {"primary_region": "nearest-receiver", "sensing_regions": "priority", "relay": "max-residual-energy",
                 "sensing_allocation": "bipartite", "mobility": "unmarked-stay", "reward": "rate-change"}}


@uavsim.hookimpl
def uavsim_strategies():
    return [uavsim.MobilityAgent.strategy("unmarked-stay", "every UAV hovers")]
