"""Strategies that return what their extension point cannot use, or raise: each is refused in one line naming
this plugin, before any slot runs."""
import uavsim


class NoProtocol:
    """An agent with none of the methods of uavsim.Mobility."""

    def __init__(self, spec):
        self.spec = spec


def raises(situation):
    return situation.priority[len(situation.priority)]  # one past the last region: IndexError


@uavsim.hookimpl
def uavsim_strategies():
    return [
        uavsim.Strategy("sensing_allocation", "bare-int", lambda params: lambda sit, uavs, regions, weight: 3,
                        "one region number instead of one per UAV"),
        uavsim.Strategy("mobility", "no-protocol", lambda params: NoProtocol, "agents without the protocol"),
        uavsim.Strategy("mobility", "not-callable", lambda params: NoProtocol(None), "an agent instead of a factory"),
        uavsim.Strategy("primary_region", "raises", lambda params: raises, "indexes past the last region"),
        uavsim.Strategy("reward", "scalar", lambda params: lambda rate, previous, moved: 1.0, "one float"),
    ]
