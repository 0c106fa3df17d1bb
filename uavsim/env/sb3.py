"""The vector env as a Stable-Baselines3 ``VecEnv``: every UAV of every run one index, one policy shared.

>>> from uavsim.env import vector_env
>>> venv = vector_env(16, observation="box", normalize=True).sb3()     # 16 runs x 5 UAVs = 80 indices
>>> model = stable_baselines3.PPO("MlpPolicy", venv, seed=0)

Index ``k = i * N + u`` is UAV ``u`` of lane ``i``. An index is done where its
UAV terminates (``infos[k]["terminal_observation"]`` is its last observation)
or is truncated at the episode's end (``"TimeLimit.truncated"``, so that SB3
bootstraps from the last observation instead of treating the time limit as
the end of the world). A UAV gone for the rest of its episode (terminated, or
no agent yet) is a one-step episode at every step: zero observation, reward 0,
done; so nothing after its end is learnt as if it followed from its actions.
``seed(S)`` (what ``PPO(..., seed=S)`` calls) is the scenario seed of the next
reset: the indices are runs of one topology.

:class:`FeatureVecEnv` wraps such a ``VecEnv`` for :func:`uavsim.env.training.train_ppo`: the observations
through a feature function, the rewards with an optional potential-based shaping.
"""

from __future__ import annotations

import numpy as np

from uavsim.extras import install_hint

try:
    from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
except ImportError as exc:
    raise ImportError(f"uavsim.env.sb3 needs Stable-Baselines3: {install_hint('sb3')} ({exc})") from None


class SharedPolicyVecEnv(VecEnv):
    """See the module doc; build it with ``vector_env(...).sb3()``."""

    def __init__(self, venv) -> None:
        self.venv = venv
        self.lanes, self.uavs = venv.num_envs, venv.uavs
        self.render_mode = venv.render_mode
        super().__init__(venv.num_envs * venv.uavs, venv.agent_observation_space, venv.agent_action_space)
        self.actions = None
        self.seed_next = None

    def _flat(self, obs):
        if isinstance(obs, dict):
            return {k: v.reshape((self.num_envs,) + v.shape[2:]) for k, v in obs.items()}
        return obs.reshape((self.num_envs,) + obs.shape[2:])

    def seed(self, seed=None):
        self.seed_next = None if seed is None else int(seed)
        return [self.seed_next] * self.num_envs

    def reset(self):
        obs, info = self.venv.reset(seed=self.seed_next)
        self.seed_next = None
        active = info["active"].ravel()
        self.reset_infos = [{"active": bool(x)} for x in active]
        return self._flat(obs)

    def step_async(self, actions) -> None:
        self.actions = np.asarray(actions).reshape(self.lanes, self.uavs)

    def step_wait(self):
        obs, rewards, terminations, truncations, info = self.venv.step(self.actions)
        dones = (terminations | truncations).ravel()
        timeout = (truncations & ~terminations).ravel()
        infos = [{} for _ in range(self.num_envs)]
        if dones.any():
            last = self._flat(info.get("final_obs", obs))
            for k in np.flatnonzero(dones).tolist():
                infos[k]["terminal_observation"] = ({key: v[k] for key, v in last.items()} if isinstance(last, dict)
                                                    else last[k])
                infos[k]["TimeLimit.truncated"] = bool(timeout[k])
        return self._flat(obs), rewards.ravel(), dones, infos

    def close(self) -> None:
        self.venv.close()

    def render(self, mode=None):
        return self.venv.render()

    # -- the attribute access SB3 asks of a VecEnv: every index is the same vector env --
    def get_attr(self, attr_name, indices=None):
        if attr_name == "render_mode":
            return [self.venv.render_mode] * len(self._get_indices(indices))
        return [getattr(self.venv, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name, value, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._get_indices(indices))

    def _get_indices(self, indices):
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else list(indices)


class FeatureVecEnv(VecEnvWrapper):
    """``venv`` with every observation (``terminal_observation`` included) passed through ``features``, a function
    of ``(K, ...)`` rows to ``(K, D)`` rows in ``space`` (what :func:`uavsim.env.training.train_ppo` trains on).

    With ``shaping = k > 0`` the reward gains ``k (gamma * phi(s') - phi(s))``, potential-based shaping (which
    keeps the optimal policies) with ``phi`` the last rate the observation shows (``potential(obs)``): a move
    that raised the rate is paid at once instead of only through the slots after it. ``phi`` is 0 after a
    termination; after a truncation it is the last observation's (the episode goes on beyond the time limit).
    """

    def __init__(self, venv: VecEnv, features, space, potential=None, shaping: float = 0.0,
                 gamma: float = 0.99) -> None:
        super().__init__(venv, observation_space=space)
        self.features = features
        self.potential, self.shaping, self.gamma = potential, float(shaping), float(gamma)
        self.rewards = np.zeros(venv.num_envs)  #: the last step's rewards, as the env gave them (unshaped)
        self.phi = np.zeros(venv.num_envs)

    def reset(self):
        obs = self.venv.reset()
        if self.shaping:
            self.phi = self.potential(obs)
        return self.features(obs)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self.rewards = rewards
        if self.shaping:
            after = self.potential(obs)
            nxt = after.copy()
            for k in np.flatnonzero(dones).tolist():
                info = infos[k]
                nxt[k] = (self.potential(info["terminal_observation"][None])[0]
                          if info.get("TimeLimit.truncated") else 0.0)
            rewards = rewards + self.shaping * (self.gamma * nxt - self.phi)
            self.phi = after
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = self.features(info["terminal_observation"][None])[0]
        return self.features(obs), rewards, dones, infos
