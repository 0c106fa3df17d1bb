"""Holds its process after ``UAVSIM_HOLD_AFTER`` episodes until it is killed or asked to stop (SIGINT or
SIGTERM to a ``uavsim`` command, which then unwinds at its next safe point), or until the file
``UAVSIM_HOLD_RELEASE`` names exists (then it carries on), for the fault tests that must strike while work is
still under way: they wait for an event, never race the work's speed. Without the variable it does nothing
(so a ``--resume`` with the same ``-p`` runs normally)."""
import os
import time

import uavsim
from uavsim.engine import interrupt

_seen = [0]


@uavsim.hookimpl
def uavsim_episode_end(batch, episode, record):
    limit = os.environ.get("UAVSIM_HOLD_AFTER")
    if limit is None:
        return
    _seen[0] += 1
    release = os.environ.get("UAVSIM_HOLD_RELEASE")
    while _seen[0] > int(limit) and not interrupt.requested():  # until the test kills, stops or releases it
        if release and os.path.exists(release):
            return
        time.sleep(0.01)
