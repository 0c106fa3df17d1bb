"""uavsim's envs in Gymnasium's registry: ``uavsim/SingleUav-v0``, for ``gymnasium.make`` and ``gymnasium.make_vec``.

>>> import gymnasium as gym
>>> env = gym.make("uavsim.env:uavsim/SingleUav-v0", steps=50)                # one UAV learns (single_env)
>>> envs = gym.make_vec("uavsim.env:uavsim/SingleUav-v0", num_envs=65, steps=50)   # 13 runs x 5 UAVs

Gymnasium 1.0 dropped the plugin entry points through which a package registered its envs when Gymnasium was
imported; an env is registered by importing its package. The ``module:`` prefix of the id does that import
inside ``make`` (``"uavsim.env:uavsim/SingleUav-v0"``), as does ``import uavsim.env`` (or
``gymnasium.register_envs(uavsim.env)``) before ``gym.make("uavsim/SingleUav-v0")``.

``gymnasium.make(ENV_ID, **kwargs)`` takes the arguments of :func:`uavsim.env.single_env` and returns it
wrapped in ``TimeLimit`` of the scenario's ``steps`` (the env truncates there itself), so that
``env.spec.max_episode_steps`` is that episode length whatever the scenario and ``steps=`` given; the spec
in the registry has none, since no one number is right for every scenario (a registered 600 would cut a
longer scenario's episodes short).

``gymnasium.make_vec(ENV_ID, num_envs=K, **kwargs)`` uses :func:`make_vector`, not ``SyncVectorEnv``: the
lane vector env (:func:`uavsim.env.vector_env`) with every UAV of each run one sub-env
(:class:`uavsim.env.agentvector.AgentVectorEnv`), ``K / N`` runs of ``N`` UAVs stepped together; ``K`` must
be a whole number of runs. Every UAV is moved by the actions there (one shared policy); for ``K`` copies of
``gym.make``'s env, whose other UAVs follow the mode's strategy, pass ``vectorization_mode="sync"``.
"""

from __future__ import annotations

import gymnasium
from gymnasium.wrappers import TimeLimit

from uavsim.plugin.errors import UsageError, check_integer

#: The single-UAV env's id (the arguments of :func:`uavsim.env.single_env`).
ENV_ID = "uavsim/SingleUav-v0"


def make_single(**kwargs):
    """``gymnasium.make(ENV_ID, **kwargs)``: :func:`uavsim.env.single_env` in ``TimeLimit`` of its ``steps``."""
    from uavsim.env.single import single_env

    env = single_env(**kwargs)
    return TimeLimit(env, max_episode_steps=env.par.scenario.steps)


def make_vector(num_envs: int = 1, scenario=None, mode=0, *, agent=None, render_mode=None, max_episode_steps=None,
                steps=None, **kwargs):
    """``gymnasium.make_vec(ENV_ID, num_envs=K, **kwargs)``: ``K / N`` runs of the lane vector env, one sub-env per
    UAV of each run (arguments as :func:`uavsim.env.vector_env`).

    ``agent=`` and ``render_mode=`` are refused (:class:`uavsim.UsageError`): every UAV is a sub-env, and lanes
    are not drawn; so is a ``K`` that is no whole number of runs, and a ``max_episode_steps`` other than the
    episode's ``steps`` (the lanes' episodes end together, at the scenario's steps).
    """
    from uavsim.api import open_session
    from uavsim.env.vector import VectorUavEnv
    from uavsim.scenario.options import RunOptions
    from uavsim.scenario.schema import uav_columns

    if agent is not None:
        raise UsageError("make_vec: every UAV of every run is a sub-env: agent= is for gymnasium.make (or "
                         "vectorization_mode='sync')")
    if render_mode is not None:
        raise UsageError("make_vec: the lanes are not drawn, render_mode must be None (render a run with "
                         "parallel_env(render_mode='rgb_array'))")
    num_envs = check_integer("make_vec: num_envs", num_envs, 1)
    if max_episode_steps is not None:
        max_episode_steps = check_integer("make_vec: max_episode_steps", max_episode_steps, 1)
        if steps is None:
            steps = max_episode_steps
    observation, normalize = kwargs.pop("observation", "dict"), kwargs.pop("normalize", False)
    options = RunOptions.of({**{k: kwargs.pop(k) for k in ("episodes", "grid", "regions", "uavs", "seed", "sets")
                                if k in kwargs}, "steps": steps, "mode": mode})
    plugins = kwargs.pop("plugins", ())
    if kwargs:
        raise UsageError(f"make_vec: unknown argument {sorted(kwargs)[0]!r} (those of uavsim.env.vector_env)")
    sess = open_session(scenario, options.overrides(), plugins)
    s = sess.scenario
    if max_episode_steps is not None and max_episode_steps != s.steps:
        raise UsageError(f"make_vec: max_episode_steps={max_episode_steps}, but the episodes have {s.steps} "
                         "steps, which end every lane's episode together: give steps=")
    n = uav_columns(s)
    if num_envs % n:
        lanes = num_envs // n
        nearest = " or ".join(str(k * n) for k in (lanes, lanes + 1) if k)
        raise UsageError(f"make_vec: num_envs={num_envs} is no whole number of runs of {n} UAVs (one sub-env per UAV "
                         f"of each run): use {nearest}")
    return VectorUavEnv(sess, num_envs // n, observation, normalize).agents()


def register() -> None:
    """Put :data:`ENV_ID` in Gymnasium's registry (once; importing :mod:`uavsim.env` does it)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(ENV_ID, entry_point="uavsim.env.registration:make_single",
                           vector_entry_point="uavsim.env.registration:make_vector")


register()
