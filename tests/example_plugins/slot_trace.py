"""A third-party observer plugin: counts slots and depletions through the observation hooks."""

import uavsim

SEEN = {"slots": 0, "depleted": 0, "episodes": 0, "allocations": 0}


@uavsim.hookimpl
def uavsim_slot_end(batch, slot):
    SEEN["slots"] += 1


@uavsim.hookimpl
def uavsim_uav_depleted(batch, time, lanes, uavs):
    SEEN["depleted"] += len(uavs)


@uavsim.hookimpl
def uavsim_episode_end(batch, episode, record):
    SEEN["episodes"] += 1


@uavsim.hookimpl
def uavsim_allocation(batch, time, allocations):
    SEEN["allocations"] += len(allocations)
