"""uavsim for learners: the PettingZoo ``ParallelEnv`` (:mod:`uavsim.env.parallel`), the vector env on the
engine's lanes (:mod:`uavsim.env.vector`; every UAV of every run one sub-env: :mod:`uavsim.env.agentvector`), one
UAV as a ``gymnasium.Env`` (:mod:`uavsim.env.single`, in Gymnasium's registry as ``uavsim/SingleUav-v0``:
:mod:`uavsim.env.registration`), the PettingZoo module :mod:`uavsim.env.uavsim_parallel_v0`, and the views for
Stable-Baselines3 (:mod:`uavsim.env.sb3`) and RLlib (:mod:`uavsim.env.rllib`), which need their libraries and are
imported on use.

>>> from uavsim.env import parallel_env, vector_env
"""

from uavsim.env.parallel import (FIELDS, NO_TASK, RELAY, RENDER_MODES, SENSING, BlackDeath, UavEnv,  # noqa: F401
                                 black_death, parallel_env, render_modes)
from uavsim.env.vector import VectorUavEnv, vector_env  # noqa: F401
from uavsim.env.agentvector import AgentVectorEnv  # noqa: F401
from uavsim.env.single import SingleUavEnv, single_env  # noqa: F401
from uavsim.env.registration import ENV_ID  # noqa: F401  (registers uavsim/SingleUav-v0 with Gymnasium)
from uavsim.env import uavsim_parallel_v0  # noqa: F401

__all__ = ["ENV_ID", "FIELDS", "NO_TASK", "RELAY", "RENDER_MODES", "SENSING", "AgentVectorEnv", "BlackDeath",
           "SingleUavEnv", "UavEnv", "VectorUavEnv", "black_death", "parallel_env", "render_modes", "single_env",
           "uavsim_parallel_v0", "vector_env"]
