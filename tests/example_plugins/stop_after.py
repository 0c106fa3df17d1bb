"""Stops a command after ``UAVSIM_STOP_AFTER`` episodes, as Ctrl-C would (for the checkpoint tests)."""
import os

import uavsim

_seen = [0]


@uavsim.hookimpl
def uavsim_episode_end(batch, episode, record):
    _seen[0] += 1
    if _seen[0] >= int(os.environ.get("UAVSIM_STOP_AFTER", "1000000000")):
        raise KeyboardInterrupt
