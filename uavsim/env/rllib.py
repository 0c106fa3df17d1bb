"""uavsim's env for RLlib: ``ParallelPettingZooEnv`` with the episode's end told right.

>>> from ray.tune.registry import register_env
>>> from uavsim.env.rllib import rllib_env
>>> register_env("uavsim", lambda config: rllib_env(**config))

RLlib's ``ParallelPettingZooEnv`` sets ``terminateds["__all__"]`` when every agent of a step terminated and
``truncateds["__all__"]`` when every one was truncated. At the last slot of an episode in which a UAV
runs out of energy, some agents terminate and the others are truncated: neither is "all", RLlib steps on,
and the env has no live agent. Here the episode is over when every agent of the step is done either way.
"""

from __future__ import annotations

from uavsim.extras import install_hint

try:
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
except ImportError as exc:
    raise ImportError(f"uavsim.env.rllib needs RLlib: {install_hint('rllib')} ({exc})") from None

from uavsim.env.parallel import parallel_env


class UavRllibEnv(ParallelPettingZooEnv):
    """See the module doc."""

    def step(self, action_dict):
        obs, rewards, terminateds, truncateds, infos = self.par_env.step(action_dict)
        over = not self.par_env.agents  # the env's own word: no live agent is left
        terminateds["__all__"] = over and all(terminateds.values())
        truncateds["__all__"] = over and not terminateds["__all__"]
        return obs, rewards, terminateds, truncateds, infos


def rllib_env(**kwargs) -> UavRllibEnv:
    """``parallel_env(**kwargs)`` for RLlib (``register_env("uavsim", lambda config: rllib_env(**config))``)."""
    return UavRllibEnv(parallel_env(**kwargs))
