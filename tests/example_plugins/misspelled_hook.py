"""A plugin author's typo: ``uavsim_strategis`` is marked as a hook implementation, but uavsim has no such hook."""
import uavsim


@uavsim.hookimpl
def uavsim_strategis():
    return [uavsim.MobilityAgent.strategy("typo-stay")]
