"""uavsim as a PettingZoo environment module, named and versioned as PettingZoo's own (``pistonball_v6``).

>>> from uavsim.env import uavsim_parallel_v0
>>> env = uavsim_parallel_v0.parallel_env(steps=50)   # the ParallelEnv (uavsim.env.parallel_env)
>>> aec = uavsim_parallel_v0.env(steps=50)            # the same as an AEC env, PettingZoo's parallel_to_aec

The version is that of the env's behaviour (spaces, rewards, ends): it changes when a trained agent would
see another env. ``metadata["name"]`` is the module's name.
"""

from __future__ import annotations

from pettingzoo.utils.conversions import parallel_to_aec

from uavsim.env.parallel import parallel_env

__all__ = ["env", "parallel_env"]


def env(**kwargs):
    """:func:`parallel_env` ``(**kwargs)`` as an AEC env (PettingZoo's ``parallel_to_aec``, order-enforced)."""
    return parallel_to_aec(parallel_env(**kwargs))
