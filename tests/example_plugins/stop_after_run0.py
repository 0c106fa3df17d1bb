"""A test observer: interrupts the command when run 1 finishes its last episode, as Ctrl-C would there."""

import uavsim


@uavsim.hookimpl
def uavsim_episode_end(batch, episode, record):
    if 1 in batch.runs and episode == batch.scenario.episodes - 1:
        raise KeyboardInterrupt
