"""A plugin whose mode names a mobility strategy that no plugin offers."""
import uavsim


@uavsim.hookimpl
def uavsim_modes():
    return {11: {"primary_region": "nearest-receiver", "sensing_regions": "priority",
                 "relay": "max-residual-energy", "sensing_allocation": "bipartite",
                 "mobility": "teleport", "reward": "rate-change"}}
