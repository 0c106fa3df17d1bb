"""A broken plugin: its scenario check fails with an unexpected exception."""
import uavsim


@uavsim.hookimpl
def uavsim_configure(scenario, source):
    return {}["missing"]
