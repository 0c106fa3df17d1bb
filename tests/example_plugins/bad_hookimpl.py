"""A broken plugin: a hook implementation with an argument the hook does not have."""
import uavsim


@uavsim.hookimpl
def uavsim_episode_end(batch, episode, record, colour):
    pass
