"""An allocation strategy that takes a minute, as a phase without a safe point (a huge matching) would."""
import time

import uavsim


def slow(sit, uavs, regions, weight):
    time.sleep(60)
    return list(regions[:len(uavs)])


@uavsim.hookimpl
def uavsim_strategies():
    return [uavsim.Strategy("sensing_allocation", "slow", lambda params: slow, "sleeps a minute, then in order")]
