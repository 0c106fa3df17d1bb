"""A test observer: at every episode's end, puts the file $UAVSIM_SWAP_WITH in place of $UAVSIM_SWAP_POLICY.

It stands for a user who overwrites a policy file while a command that uses it runs.
"""

import os
import shutil

import uavsim


@uavsim.hookimpl
def uavsim_episode_end(batch, episode, record):
    target = os.environ["UAVSIM_SWAP_POLICY"]
    tmp = f"{target}.{os.getpid()}.swap"
    shutil.copyfile(os.environ["UAVSIM_SWAP_WITH"], tmp)
    os.replace(tmp, target)  # whole, as an editor saves it
