"""A broken plugin: its strategies hook returns something that is not a Strategy."""
import uavsim


@uavsim.hookimpl
def uavsim_strategies():
    return ["not a strategy"]
