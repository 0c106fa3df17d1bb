"""The lane vector env with every UAV of every run one sub-env: a Gymnasium ``VectorEnv`` of single agents.

>>> from uavsim.env import vector_env
>>> envs = vector_env(13, observation="box", normalize=True).agents()   # 13 runs x 5 UAVs = 65 sub-envs
>>> obs, infos = envs.reset(seed=1)                                       # (65, 12)
>>> obs, rewards, terminations, truncations, infos = envs.step(envs.action_space.sample())

What ``gymnasium.make_vec("uavsim/SingleUav-v0", num_envs=K)`` returns (:mod:`uavsim.env.registration`).
Sub-env ``k = i * N + u`` is UAV ``u`` of lane ``i`` of :class:`uavsim.env.vector.VectorUavEnv`: its
spaces are one UAV's (``single_observation_space`` that of ``single_env``, ``single_action_space``
``Discrete(5)``), and its arrays ``(K, ...)`` are the vector env's ``(R, N, ...)`` flattened, nothing else
computed. Every UAV's moves come from the actions (one shared policy), where in ``single_env`` the UAVs other
than ``agent`` follow the mode's strategy.

The vector env's conventions hold (``autoreset_mode`` ``SAME_STEP``): the lanes' episodes end at the same
slot, where the live UAVs are truncated and the step returns the next episode's first observations, the last
ones in ``infos["final_obs"]`` (Gymnasium's form: an object array of one observation per sub-env, None where
the sub-env goes on, with the mask ``infos["_final_obs"]``). A UAV that terminated, or is no agent yet (a
joiner), is a one-step episode at every step until then (zero observation, Stay only in the mask, reward 0,
``terminations`` true): ``infos["active"]`` tells the sub-envs that are agents now, ``infos["learns"]`` the
steps that are transitions to learn from. So ``gymnasium.wrappers.vector.RecordEpisodeStatistics`` records
every live UAV's episode with its return and length, and a 0-return, 1-step episode for each such waiting step.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.vector import VectorEnv
from gymnasium.vector.utils import batch_space

from uavsim.plugin.errors import InvalidAction


class AgentVectorEnv(VectorEnv):
    """See the module doc; build it with ``vector_env(R, ...).agents()``."""

    def __init__(self, venv) -> None:
        self.venv = venv
        self.lanes, self.uavs = venv.num_envs, venv.uavs
        self.num_envs = K = self.lanes * self.uavs
        self.metadata = dict(venv.metadata)
        self.render_mode = None  # lanes are not drawn: render a run with parallel_env(render_mode=...)
        self.single_observation_space = venv.agent_observation_space
        self.single_action_space = spaces.Discrete(5)
        self.observation_space = batch_space(self.single_observation_space, K)
        self.action_space = batch_space(self.single_action_space, K)
        self._all = np.ones(K, dtype=np.bool_)

    def _flat(self, x):
        """``(R, N, ...)`` as ``(R * N, ...)`` (views of the vector env's fresh arrays)."""
        if isinstance(x, dict):
            return {k: v.reshape((self.num_envs,) + v.shape[2:]) for k, v in x.items()}
        return x.reshape((self.num_envs,) + x.shape[2:])

    def _info(self, info: dict) -> dict:
        """The vector env's infos per sub-env, each with Gymnasium's mask ``_key`` (every sub-env has them)."""
        K = self.num_envs
        out = {"active": info["active"].reshape(K), "_active": np.ones(K, dtype=np.bool_)}
        if "learns" in info:
            out["learns"], out["_learns"] = info["learns"].reshape(K), np.ones(K, dtype=np.bool_)
        return out

    def reset(self, *, seed=None, options=None):
        """As :meth:`uavsim.env.vector.VectorUavEnv.reset` (one scenario seed for every sub-env)."""
        obs, info = self.venv.reset(seed=seed, options=options)
        if seed is not None:  # Gymnasium's np_random, as the vector env seeds its own (uavsim draws nothing from it)
            super().reset(seed=int(self.venv.scenario.seed))
        return self._flat(obs), self._info(info)

    def step(self, actions):
        K = self.num_envs
        given = np.asarray(actions)
        if given.shape != (K,):
            raise InvalidAction(f"step: actions must have shape (num_envs,) = ({K},), one per UAV of each run, got "
                                f"{given.shape}")
        obs, rewards, terminations, truncations, info = self.venv.step(given.reshape(self.lanes, self.uavs))
        out = self._info(info)
        term, trunc = terminations.reshape(K), truncations.reshape(K)
        # Truncations come only at the lanes' common end, which brings final_obs: else only terminations are done.
        ended = "final_obs" in info
        if ended or term.any():
            dones = term | trunc if ended else term.copy()
            last = self._flat(info["final_obs"] if ended else obs)
            final = np.full(K, None, dtype=object)
            for k in np.flatnonzero(dones).tolist():
                final[k] = {key: v[k] for key, v in last.items()} if isinstance(last, dict) else last[k]
            out["final_obs"], out["_final_obs"] = final, dones
        return self._flat(obs), rewards.reshape(K), term, trunc, out

    def results(self):
        """The episodes finished since the last seeded reset, as ``uavsim run`` records them."""
        return self.venv.results()

    def close_extras(self, **kwargs) -> None:
        self.venv.close()
