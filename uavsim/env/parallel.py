"""uavsim as a PettingZoo ``ParallelEnv``: train your own agents on the paper's problem.

>>> from uavsim.env import parallel_env
>>> env = parallel_env(steps=50)
>>> obs, infos = env.reset(seed=1)
>>> obs, rewards, terminations, truncations, infos = env.step({a: 4 for a in env.agents})

One agent per UAV (``uav_0`` ...; every UAV that can ever exist, joiners
included, is in ``possible_agents``). One env episode is one episode of the
engine: :meth:`UavEnv.step` is one slot, its actions the slot's moves in place
of the scenario's mobility strategy, run by the same SimPy processes, kernels
and metrics as ``uavsim run`` (:mod:`uavsim.engine.stepping`). The episodes of a run
follow one another as in ``uavsim run`` (the emergency centre allocates once,
at the run's start; a dynamic scenario's events and re-allocations go on
across its episodes); after the scenario's ``episodes`` the next ``reset()``
starts the next run. :meth:`UavEnv.results` holds the usual episode rows.

Per agent, the observation is a ``Dict``: ``observation`` (float32, 7, see
:data:`FIELDS`) and ``action_mask`` (int8, 5: the actions that stay in the
region; only Stay while the UAV flies to a new region or has no task), or with
``observation="box"`` both in one float32 ``Box`` of 12; ``normalize=True`` maps
the fields into [0, 1] with finite bounds (:mod:`uavsim.engine.observations`). Actions are
``Discrete(5)`` (0 UP, 1 DOWN, 2 LEFT, 3 RIGHT, 4 STAY); an action that would
leave the region is taken as Stay. The reward is the scenario's reward
strategy's (eq:reward), 0 in a slot the UAV does not learn from (flying, or
dead before or after it), as summed in ``episodes.csv``. An agent terminates
when its battery is depleted or it fails; every live agent is truncated after
the episode's ``steps`` slots. ``render_mode="rgb_array"`` or ``"human"`` draws
the run as ``uavsim animate`` does (:mod:`uavsim.viz.render`); ``metadata["render_modes"]``
lists ``"human"`` only where a window can open (:func:`render_modes`).

As a PettingZoo environment module: :mod:`uavsim.env.uavsim_parallel_v0` (``parallel_env()``, ``env()``).
"""

from __future__ import annotations

import numpy as np

from uavsim.extras import install_hint

try:
    from gymnasium import spaces
    from pettingzoo import ParallelEnv
except ImportError as exc:  # the optional extra is missing: say which
    raise ImportError(f"uavsim.env needs PettingZoo and Gymnasium: {install_hint('rl')} ({exc})") from None

from collections.abc import Mapping

from uavsim.api import open_session
from uavsim.scenario.options import RunOptions
from uavsim.plugin.registry import offered
from uavsim.io.results import Results
from uavsim.plugin.errors import InvalidAction, UsageError, check_integer, is_integer, show
from uavsim.scenario.schema import MAX_SEED, Scenario, apply_overrides, uav_columns
from uavsim.engine.metrics import episode_columns
from uavsim.engine.observations import FIELDS, NO_TASK, RELAY, SENSING, ObservationModel, Reader, observe  # noqa: F401
from uavsim.io.columns import COLUMNS
from uavsim.physics.topology import STAY
from uavsim.engine.stepping import SteppedRun

#: The render modes the env can draw in: ``"human"`` needs a window (:func:`render_modes` says where it can open).
RENDER_MODES = ("rgb_array", "human")


def render_modes() -> list[str]:
    """The render modes that work in this process, as the envs' ``metadata["render_modes"]`` declares them:
    ``"rgb_array"`` always, ``"human"`` only where a Tk window can open (a display, and tkinter installed), so that
    Gymnasium's and PettingZoo's checkers, which try every declared mode, pass on a headless machine too."""
    import importlib.util
    import os

    display = os.name == "nt" or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return list(RENDER_MODES) if display and importlib.util.find_spec("tkinter") is not None else ["rgb_array"]


def new_results(sess, s: Scenario, plugin: str):
    """``(label, results)``: the mode's label and an empty :class:`Results` for the episodes an env plays
    (its mobility recorded as ``external``, from ``plugin``)."""
    names, plugins, label = offered(sess.registry, s, sess.source)  # nothing built: each run builds its own
    res = Results(s, labels=[label], columns=COLUMNS + tuple(episode_columns(sess.pm.hook)))
    res.strategies[label] = {p: {"name": names[p], "plugin": plugins[p]} for p in names}
    res.strategies[label]["mobility"] = {"name": "external", "plugin": plugin}
    res.session = sess
    return label, res


def check_open(env, call: str) -> None:
    """:class:`UsageError` for ``reset`` or ``step`` on an env that was closed."""
    if getattr(env, "closed", False):
        raise UsageError(f"{call}: the env is closed; make a new one")


def refuse_running_copy(env, what: str) -> None:
    """:class:`UsageError` for ``pickle`` or ``copy.deepcopy`` of an env that has been reset: its SimPy processes are
    generators, which Python cannot copy. A fresh env (before its first ``reset``) copies, and its copy runs the
    same episodes."""
    if env.run is not None:
        raise UsageError(f"a {what} copies (pickle, copy.deepcopy) only before its first reset(): a running one "
                         "holds SimPy processes, which are generators; copy it first, or make another")


def check_render_mode(render_mode) -> None:
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise UsageError(f"render_mode must be None or one of {', '.join(RENDER_MODES)}, got {render_mode!r}")


class UavEnv(ParallelEnv):
    """The env (see the module doc); build it with :func:`parallel_env`."""

    metadata = {"name": "uavsim_parallel_v0", "render_modes": render_modes(), "is_parallelizable": True,
                "render_fps": 10}

    def __init__(self, session, observation: str = "dict", normalize: bool = False, render_mode=None,
                 outside=None) -> None:
        check_render_mode(render_mode)
        self.metadata = {**UavEnv.metadata, "render_modes": render_modes()}  # as of now (a display may come later)
        self.session = session
        self.outside = outside  # the UAV columns step() moves (None: all); the rest follow the mode's strategy
        s = session.scenario
        self.renderer = None
        if render_mode is not None:
            # Its record must see every run from the start; it checks the render budget, before the observation
            # model, which grows with the grid too.
            from uavsim.viz.render import Renderer

            self.renderer = Renderer(session, render_mode)
        self.uavs = uav_columns(s)
        self.possible_agents = [f"uav_{u}" for u in range(self.uavs)]
        self._known = frozenset(self.possible_agents)
        self.model = model = ObservationModel(s, observation, normalize)
        self.local, self.stay_row = model.local, model.stay_row
        # Every mask an agent can have is a row of the model's table: shown as read-only views.
        self.mask_rows = list(model.masks)
        self._raw = observation == "dict" and not normalize  # the fields as read: no transform
        self._observation_spaces = {a: model.space for a in self.possible_agents}
        self._action_spaces = {a: spaces.Discrete(5) for a in self.possible_agents}
        # The buffers the engine's arrays are read into, every step (one lane).
        self.reader = r = Reader(model, 1, self.uavs)
        self.obs, self.mask_index, self.present, self.rewards = r.obs, r.mask_row, r.present, r.rewards
        self.agents: list[str] = []
        self.cols: list[int] = []  # the agents' UAV columns
        self.run = None
        self.scenario = s
        self.next_run = 0
        self._results = None
        self.first_allocations: dict = {}
        self.render_mode = render_mode
        self.closed = False  # close() is final: reset() and step() refuse afterwards

    def __getstate__(self) -> dict:
        refuse_running_copy(self, "parallel env")
        return self.__dict__

    # -- spaces (one object per agent, the same at every call) --
    def observation_space(self, agent):
        return self._observation_spaces[agent]

    def action_space(self, agent):
        return self._action_spaces[agent]

    # -- episodes --
    def reset(self, seed=None, options=None):
        """The next episode of the run (the next run after the last one, or when called mid-episode).

        ``seed`` starts afresh: the scenario's seed becomes ``seed`` (topology and every stream,
        as ``uavsim run --seed``), at run 0, with no results yet. ``options={"run": k}`` starts
        run ``k`` of the scenario (afresh when given with a seed), as lane ``k`` of :func:`uavsim.env.vector_env`.
        """
        check_open(self, "reset")
        if seed is not None:
            seed = check_integer("reset: seed", seed, 0, MAX_SEED)
        if options is not None and not isinstance(options, Mapping):
            raise UsageError(f"reset: options must be a dict or None, got {type(options).__name__}")
        run = None if not options or options.get("run") is None else check_integer("reset: options['run']",
                                                                                   options["run"], 0)
        if seed is not None or self._results is None:
            if seed is not None:
                self.scenario = apply_overrides(self.session.scenario, {"seed": seed},
                                                registry=self.session.registry)
            self._new_results()
            self.next_run, self.run = 0, None
            self.first_allocations = {}
        if run is not None:
            self.next_run, self.run = run, None
        r = self.run
        if r is not None and r.t is None and not r.finished:
            r.advance()  # after an episode's end: on to the next episode's first slot
        if r is None or r.finished or r.t != 0:
            self._start_run()
        self._read(first=True)
        self.cols = [u for u, p in enumerate(self.present[0].tolist()) if p]
        self.agents = [self.possible_agents[u] for u in self.cols]
        obs = self._observations(self.agents, self.cols)
        if not self.agents:  # no UAV could start (the flight to its region took its energy)
            self._play_out()
        return obs, {a: {} for a in self.agents}

    def _observations(self, agents, cols) -> dict:
        """Each agent's observation, in the env's format: one fresh array per agent (kept ones stay as they were)."""
        if self._raw:
            rows, masks, index = list(self.obs[0].copy()), self.mask_rows, self.mask_index[0].tolist()
            return {a: {"observation": rows[u], "action_mask": masks[index[u]]} for a, u in zip(agents, cols)}
        batch = self.model.batched(self.obs, self.mask_index)
        if isinstance(batch, dict):
            rows, masks = list(batch["observation"][0]), list(batch["action_mask"][0])
            return {a: {"observation": rows[u], "action_mask": masks[u]} for a, u in zip(agents, cols)}
        rows = list(batch[0])
        return {a: rows[u] for a, u in zip(agents, cols)}

    def _start_run(self) -> None:
        s = self.scenario
        chosen = self.session.strategies(s)  # the factories ran once; each run builds its own agents
        self.run = SteppedRun(s, chosen, self.next_run, self.session.pm.hook, self._results, label=self.label,
                              first_allocations=self.first_allocations, outside=self.outside)
        self.next_run += 1

    def _new_results(self) -> None:
        self.label, self._results = new_results(self.session, self.scenario, "uavsim.env")

    def _actions(self, actions) -> list[int]:
        """Every UAV column's action (Stay for an agent without one); :class:`InvalidAction` for anything that is
        not a dict of known agents to integers 0..4 (nothing is rounded: 2.5 and True are refused)."""
        if not isinstance(actions, Mapping):
            raise InvalidAction(f"step: actions must be a dict {{agent: action}}, got {type(actions).__name__}")
        if not self._known.issuperset(actions):
            bad = next(a for a in actions if a not in self._known)
            raise InvalidAction(f"step: unknown agent {show(bad)} (the agents are uav_0 .. uav_{self.uavs - 1})")
        get = actions.get
        chosen = [get(a, STAY) for a in self.possible_agents]  # an agent without an action stays
        if not all(type(x) is int for x in chosen):  # numpy integers are fine; floats, bools and the rest are not
            for a, x in zip(self.possible_agents, chosen):
                if not is_integer(x):
                    raise InvalidAction(f"step: {a}: action {show(x)} ({type(x).__name__}) is not an integer of "
                                        f"Discrete(5) (0 UP, 1 DOWN, 2 LEFT, 3 RIGHT, 4 STAY)")
            chosen = [int(x) for x in chosen]
        if min(chosen) < 0 or max(chosen) > STAY:
            bad = next((a, x) for a, x in zip(self.possible_agents, chosen) if not 0 <= x <= STAY)
            raise InvalidAction(f"step: {bad[0]}: action {bad[1]} is outside Discrete(5) (0 UP, 1 DOWN, 2 LEFT, "
                                "3 RIGHT, 4 STAY)")
        return chosen

    def step(self, actions):
        check_open(self, "step")
        agents = self.agents
        if not agents:
            raise UsageError("step: no live agent: the episode is over, call reset()")
        chosen = self._actions(actions)
        run = self.run
        run.driver.given[0] = chosen
        run.advance()
        end = run.t is None
        self._read(first=False)
        present, rewards = self.present[0].tolist(), self.rewards[0].tolist()
        learns = run.batch.slots.learns[0].tolist()
        cols = self.cols
        obs = self._observations(agents, cols)
        if len(cols) < self.uavs:  # some agents have ended: pick the live ones' columns
            present, rewards, learns = ([x[u] for u in cols] for x in (present, rewards, learns))
        rew = dict(zip(agents, rewards))
        if all(present):
            term = dict.fromkeys(agents, False)
            trunc = dict.fromkeys(agents, end)
        else:
            term = {a: not p for a, p in zip(agents, present)}
            trunc = {a: end and p for a, p in zip(agents, present)}
        infos = {a: {"learns": x} for a, x in zip(agents, learns)}
        if end:
            self.agents, self.cols = [], []
        elif not all(present):  # terminated agents leave until the next episode
            self.cols = [u for u, p in zip(cols, present) if p]
            self.agents = [self.possible_agents[u] for u in self.cols]
            if not self.agents:
                self._play_out()
        return obs, rew, term, trunc, infos

    def _play_out(self) -> None:
        """Every UAV is dead: the episode's remaining slots pass (nothing moves), and the episode is recorded."""
        run = self.run
        run.driver.given[0] = STAY
        while run.t is not None:
            run.advance()

    def _read(self, first: bool) -> None:
        self.reader.read(self.run.batch, first, self.run.driver.reward)

    # -- pictures --
    def render(self):
        """The current slot drawn as ``uavsim animate`` draws a frame: an RGB array ``(H, W, 3)`` uint8
        (``render_mode="rgb_array"``), or shown in a window (``"human"``). None without a render mode."""
        if self.render_mode is None:
            import warnings

            warnings.warn("render() without a render_mode: pass render_mode='rgb_array' or 'human' to parallel_env")
            return None
        if self.run is None:
            raise ValueError("render() before reset(): there is no run to draw yet")
        return self.renderer.render(self.run.batch, lane=0)

    def results(self) -> Results:
        """The episodes finished since the last seeded reset, as ``uavsim run`` records them
        (``results().save_csv(path)`` writes ``episodes.csv``)."""
        if self._results is None:
            self._new_results()
        return self._results

    @property
    def view(self):
        """The read-only :class:`uavsim.plugin.protocol.BatchView` of the current run (what observer hooks see)."""
        return self.run.batch.view

    def close(self) -> None:
        """Free the run and the renderer; the env is done: ``reset`` and ``step`` raise :class:`uavsim.UsageError`
        afterwards (a second ``close`` does nothing)."""
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None
        self.run = None
        self.agents, self.cols = [], []
        self.closed = True


def parallel_env(scenario=None, mode=0, *, runs=None, episodes=None, steps=None, grid=None, regions=None, uavs=None,
                 seed=None, sets: dict | None = None, plugins=(), observation: str = "dict", normalize: bool = False,
                 render_mode=None) -> UavEnv:
    """The env of ``scenario`` (a TOML path, a dict or None: the default) in ``mode``.

    The overrides are those of :func:`uavsim.simulate`, checked the same way (a bad one raises
    :class:`uavsim.ScenarioError`; ``sets`` that is no dict or ``plugins`` that is a string,
    :class:`uavsim.UsageError`). The env's moves replace the mode's mobility strategy; every
    other strategy (allocation, relay, reward, disaster model) is the mode's. ``observation``
    (``"dict"`` or ``"box"``) and ``normalize`` shape the observations (:mod:`uavsim.engine.observations`);
    ``render_mode`` is None, ``"rgb_array"`` or ``"human"``.

    ``step`` raises :class:`uavsim.InvalidAction` for actions that are not a dict, an agent not in
    ``possible_agents``, or an action that is not an integer 0..4 (a float or a bool is refused,
    never rounded); ``reset`` raises :class:`uavsim.UsageError` for a seed that is not an integer
    in 0..2^64-1, options that are not a dict, or an ``options["run"]`` that is not an integer >= 0.
    """
    check_render_mode(render_mode)
    sess = open_session(scenario, RunOptions.of(locals()).overrides(), plugins)
    return UavEnv(sess, observation, normalize, render_mode)


class BlackDeath(ParallelEnv):
    """``env`` with a fixed set of agents, for SuperSuit's vector envs and SB3 (``black_death(env)``).

    Every possible agent is in every step's dictionaries until the episode's end. A UAV that is no
    agent now (terminated, or failed for good) shows the zero observation (Stay only in the mask), reward
    0 and ``terminations`` true at every step: one-step episodes that teach nothing. So the episode ends
    for all at once, at the truncation of the live agents (or when every UAV has terminated), which
    ``supersuit.pettingzoo_env_to_vec_env_v1`` reads correctly. (``supersuit.black_death_v3`` combines
    terminations and truncations with AND, so that a truncated episode never ends for it.)
    """

    def __init__(self, env: UavEnv) -> None:
        self.env = env
        self.possible_agents = env.possible_agents
        self.metadata, self.render_mode = env.metadata, env.render_mode
        self.agents: list[str] = []
        self._zero = env.model.zeros()

    def __getattr__(self, name):
        if name == "env":  # not set yet (while unpickling: SuperSuit copies envs with cloudpickle)
            raise AttributeError(name)
        return getattr(self.env, name)

    @property
    def unwrapped(self):
        return self.env

    def observation_space(self, agent):
        return self.env.observation_space(agent)

    def action_space(self, agent):
        return self.env.action_space(agent)

    def _fill(self, obs):
        zero = self._zero
        return {a: obs[a] if a in obs else (dict(zero) if isinstance(zero, dict) else zero.copy())
                for a in self.possible_agents}

    def reset(self, seed=None, options=None):
        obs, infos = self.env.reset(seed=seed, options=options)
        self.agents = list(self.possible_agents) if self.env.agents else []
        return self._fill(obs), {a: infos.get(a, {}) for a in self.possible_agents}

    def step(self, actions):
        if not self.agents:
            raise UsageError("step: no live agent: the episode is over, call reset()")
        live, known = set(self.env.agents), self.env._known
        if isinstance(actions, Mapping):  # a gone agent's action is dropped; an unknown agent is refused by env.step
            actions = {a: x for a, x in actions.items() if a in live or a not in known}
        obs, rewards, term, trunc, infos = self.env.step(actions)
        out = self._fill(obs)
        rew = {a: rewards.get(a, 0.0) for a in self.possible_agents}
        terminated = {a: term.get(a, a not in live) for a in self.possible_agents}
        truncated = {a: trunc.get(a, False) for a in self.possible_agents}
        info = {a: infos.get(a, {"learns": False}) for a in self.possible_agents}
        if not self.env.agents:  # the episode is over, for every agent
            self.agents = []
        return out, rew, terminated, truncated, info

    def render(self):
        return self.env.render()

    def close(self) -> None:
        self.env.close()


def black_death(env: UavEnv) -> BlackDeath:
    """``env`` with a fixed set of agents for SuperSuit and SB3 (see :class:`BlackDeath`)."""
    return BlackDeath(env)
