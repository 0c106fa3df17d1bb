"""uavsim for learners: the PettingZoo ``ParallelEnv`` (:mod:`uavsim.env.parallel`), the vector env on the
engine's lanes (:mod:`uavsim.env.vector`), one UAV as a ``gymnasium.Env`` (:mod:`uavsim.env.single`), and the views for Stable-Baselines3 (:mod:`uavsim.env.sb3`) and
RLlib (:mod:`uavsim.env.rllib`), which need their libraries and are imported on use.

>>> from uavsim.env import parallel_env, vector_env
"""

from uavsim.env.parallel import (FIELDS, NO_TASK, RELAY, RENDER_MODES, SENSING, BlackDeath, UavEnv,  # noqa: F401
                                 black_death, parallel_env)
from uavsim.env.vector import VectorUavEnv, vector_env  # noqa: F401
from uavsim.env.single import SingleUavEnv, single_env  # noqa: F401

__all__ = ["FIELDS", "NO_TASK", "RELAY", "RENDER_MODES", "SENSING", "BlackDeath", "SingleUavEnv", "UavEnv",
           "VectorUavEnv", "black_death", "parallel_env", "single_env", "vector_env"]
