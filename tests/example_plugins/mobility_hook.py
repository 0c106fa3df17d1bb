"""A hook per extension point, as a newcomer might guess one: uavsim has none (uavsim_strategies offers them all)."""
import uavsim


@uavsim.hookimpl
def uavsim_mobilty():
    return uavsim.MobilityAgent
