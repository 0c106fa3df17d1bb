"""One UAV as a single-agent ``gymnasium.Env``: it learns, every other UAV follows its mode's own strategies.

>>> from uavsim.env import single_env
>>> env = single_env(agent=0, observation="box", normalize=True, steps=50)
>>> obs, info = env.reset(seed=1)
>>> obs, reward, terminated, truncated, info = env.step(4)

The engine runs the scenario as :func:`uavsim.env.parallel_env` does (same SimPy processes, kernels and
metrics), but only UAV ``agent``'s moves come from ``step``; the mode's mobility strategy (Q-learning in
mode 0) moves the others, seeing every call it sees in ``uavsim run`` (and learning from UAV ``agent``'s
moves too, as it would from its own). Observation and action spaces are that UAV's in ``parallel_env``.
``terminated``: the UAV's battery is depleted or it failed; ``truncated``: the episode's ``steps`` slots are
over. After a termination the next ``reset()`` lets the other UAVs play the episode out, then starts the next
episode (and after the last episode of a run, the next run), as ``parallel_env`` does. Gymnasium's
``check_env`` passes on it (tests/env/test_env_checkers.py), and Stable-Baselines3 takes it as it is
(``PPO("MlpPolicy", single_env(observation="box", normalize=True))``), with no SuperSuit. Gymnasium's
registry has it as ``uavsim/SingleUav-v0`` (:mod:`uavsim.env.registration`).
"""

from __future__ import annotations

import gymnasium

from uavsim.api import open_session
from uavsim.env.parallel import UavEnv, check_open, check_render_mode, render_modes
from uavsim.plugin.errors import UsageError, check_integer
from uavsim.scenario.options import RunOptions
from uavsim.scenario.schema import MAX_SEED, uav_columns


class SingleUavEnv(gymnasium.Env):
    """See the module doc; build it with :func:`single_env`."""

    metadata = {"render_modes": render_modes(), "render_fps": 10}

    def __init__(self, session, agent: int = 0, observation: str = "dict", normalize: bool = False,
                 render_mode=None) -> None:
        self.metadata = {**SingleUavEnv.metadata, "render_modes": render_modes()}
        # Any of possible_agents: a UAV that joins later (a uav_join event) learns from its first episode in the air.
        agent = check_integer("single_env: agent", agent, 0, uav_columns(session.scenario) - 1)
        self.par = UavEnv(session, observation, normalize, render_mode, outside=[agent])
        self.agent = self.par.possible_agents[agent]
        self.observation_space = self.par.observation_space(self.agent)
        self.action_space = self.par.action_space(self.agent)
        self.render_mode = render_mode
        self.uavs = uav_columns(session.scenario)

    def reset(self, *, seed=None, options=None):
        check_open(self.par, "reset")
        if seed is not None:  # refused as parallel_env refuses it (UsageError), before Gymnasium's own check
            seed = check_integer("reset: seed", seed, 0, MAX_SEED)
        super().reset(seed=seed)  # Gymnasium's np_random (uavsim's streams come from the scenario seed)
        par = self.par
        run = par.run
        if seed is None and not options and run is not None and run.t not in (None, 0):
            par._play_out()  # the agent ended before the episode: the others play it out
        obs, infos = par.reset(seed=seed, options=options)
        for _ in range(par.scenario.episodes * par.scenario.runs + 1):
            if self.agent in obs:
                return _own(obs[self.agent]), infos[self.agent]
            par._play_out()  # not live at this episode's start (not joined yet, failed, or no energy to fly)
            obs, infos = par.reset()
        raise UsageError(f"reset: {self.agent} is live in no episode of this scenario (it never joins, or "
                         "cannot reach its region)")

    def step(self, action):
        check_open(self.par, "step")
        if self.agent not in self.par.agents:
            raise UsageError(f"step: {self.agent}'s episode is over, call reset()")
        obs, rewards, terminations, truncations, infos = self.par.step({self.agent: action})
        a = self.agent
        return _own(obs[a]), float(rewards[a]), bool(terminations[a]), bool(truncations[a]), infos[a]

    def render(self):
        return self.par.render()

    def close(self) -> None:
        self.par.close()


def _own(obs):
    """The observation with nothing shared between calls (the parallel env shows each mask as a read-only row of
    one table; Gymnasium's checker requires fresh data at every call)."""
    return {"observation": obs["observation"], "action_mask": obs["action_mask"].copy()} if isinstance(obs, dict) \
        else obs


def single_env(scenario=None, mode=0, agent: int = 0, *, runs=None, episodes=None, steps=None, grid=None,
               regions=None, uavs=None, seed=None, sets: dict | None = None, plugins=(), observation: str = "dict",
               normalize: bool = False, render_mode=None) -> SingleUavEnv:
    """UAV ``agent`` of ``scenario`` in ``mode`` as a ``gymnasium.Env`` (arguments as :func:`uavsim.env.parallel_env`)."""
    check_render_mode(render_mode)
    return SingleUavEnv(open_session(scenario, RunOptions.of(locals()).overrides(), plugins), agent, observation,
                        normalize, render_mode)
