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
region; only Stay while the UAV flies to a new region or has no task). Actions are
``Discrete(5)`` (0 UP, 1 DOWN, 2 LEFT, 3 RIGHT, 4 STAY); an action that would
leave the region is taken as Stay. The reward is the scenario's reward
strategy's (eq:reward), 0 in a slot the UAV does not learn from (flying, or
dead before or after it), as summed in ``episodes.csv``. An agent terminates
when its battery is depleted or it fails; every live agent is truncated after
the episode's ``steps`` slots.
"""

from __future__ import annotations

import numba
import numpy as np
try:
    from gymnasium import spaces
    from pettingzoo import ParallelEnv
except ImportError as exc:  # the optional extra is missing: say which
    raise ImportError(f"uavsim.env needs PettingZoo and Gymnasium: pip install 'uavsim[rl]' ({exc})") from None

from collections.abc import Mapping

from uavsim.engine import slotkernels
from uavsim.api import open_session
from uavsim.scenario.options import RunOptions
from uavsim.engine.batch import choose, offered
from uavsim.io.results import Results
from uavsim.plugin.errors import InvalidAction, UsageError, check_integer, is_integer
from uavsim.plugin.params import show
from uavsim.scenario.schema import MAX_SEED, apply_overrides, uav_columns
from uavsim.engine.metrics import episode_columns
from uavsim.io.columns import COLUMNS
from uavsim.physics.topology import STAY, action_tables, local_cells
from uavsim.engine.stepping import SteppedRun

#: The entries of an agent's ``observation`` vector, in order.
FIELDS = ("cell", "x", "y", "role", "region", "energy", "rate")
#: ``role``'s values.
SENSING, RELAY, NO_TASK = 0, 1, 2


@numba.njit(cache=True, nogil=True)
def observe(F, B, I, region, relay, joined, failed, local, first, reward, learns, stay_row, obs, mask_row, present,
            rewards):
    """Lane 0's observations, action-mask rows, live agents and settled rewards, written into the buffers.

    ``rate`` is the last slot's ``r_i(t)``, or at an episode's first slot the rate at the start cell
    (``r(t-1)`` of SPEC 5).
    """
    for u in range(obs.shape[0]):
        s = I[slotkernels.STATE, 0, u]
        r = region[0, u]
        alive = B[slotkernels.ALIVE, 0, u]
        obs[u, 0] = s
        obs[u, 1] = local[s, 0]
        obs[u, 2] = local[s, 1]
        obs[u, 3] = RELAY if relay[0] == u else SENSING if r >= 0 else NO_TASK
        obs[u, 4] = r
        obs[u, 5] = F[slotkernels.ENERGY, 0, u]
        obs[u, 6] = F[slotkernels.PREV_RATE, 0, u] if first else F[slotkernels.RATE, 0, u]
        mask_row[u] = s if alive and I[slotkernels.FLIGHT, 0, u] == 0 else stay_row
        # Live: alive, or waiting: for a task (a joiner before its allocation) or to join. Not failed.
        present[u] = not joined[0, u] or (not failed[0, u] and (alive or r < 0))
        rewards[u] = reward[0, u] if learns[0, u] else 0.0


class UavEnv(ParallelEnv):
    """The env (see the module doc); build it with :func:`parallel_env`."""

    metadata = {"name": "uavsim_v0", "render_modes": [], "is_parallelizable": True}
    render_mode = None

    def __init__(self, session) -> None:
        self.session = session
        s = session.scenario
        self.uavs = uav_columns(s)
        self.possible_agents = [f"uav_{u}" for u in range(self.uavs)]
        self._known = frozenset(self.possible_agents)
        (l1, l2), (mx, my) = s["world"]["grid"], s["world"]["regions"]
        shape = (l1 // mx, l2 // my)
        available, _ = action_tables(shape)
        states = shape[0] * shape[1]
        self.local = local_cells(shape)
        # Every mask an agent can have is a row of this table (the last: Stay only): shown as read-only views.
        masks = np.zeros((states + 1, 5), dtype=np.int8)
        masks[:states] = available
        masks[states, STAY] = 1
        masks.flags.writeable = False
        self.mask_rows = list(masks)
        self.stay_row = states
        energy = max([s["uav"]["energy_max"]] + [float(ev["energy"]) for ev in s["events"]
                                                 if ev["kind"] == "uav_join" and "energy" in ev])
        low = np.array([0, 0, 0, 0, -1, 0, 0], dtype=np.float32)
        high = np.array([states - 1, shape[0] - 1, shape[1] - 1, NO_TASK, mx * my - 1, energy, np.inf],
                        dtype=np.float32)
        self._observation_spaces = {a: spaces.Dict({"observation": spaces.Box(low, high, dtype=np.float32),
                                                    "action_mask": spaces.Box(0, 1, (5,), dtype=np.int8)})
                                    for a in self.possible_agents}
        self._action_spaces = {a: spaces.Discrete(5) for a in self.possible_agents}
        # The buffers the engine's arrays are read into, every step.
        self.obs = np.zeros((self.uavs, len(FIELDS)), dtype=np.float32)
        self.mask_index = np.zeros(self.uavs, dtype=np.int64)
        self.present = np.zeros(self.uavs, dtype=np.bool_)
        self.rewards = np.zeros(self.uavs)
        self.agents: list[str] = []
        self.cols: list[int] = []  # the agents' UAV columns
        self.run = None
        self.scenario = s
        self.next_run = 0
        self._results = None
        self.first_allocations: dict = {}

    # -- spaces (one object per agent, the same at every call) --
    def observation_space(self, agent):
        return self._observation_spaces[agent]

    def action_space(self, agent):
        return self._action_spaces[agent]

    # -- episodes --
    def reset(self, seed=None, options=None):
        """The next episode of the run (the next run after the last one, or when called mid-episode).

        ``seed`` starts afresh: the scenario's seed becomes ``seed`` (topology and every stream,
        as ``uavsim run --seed``), at run 0, with no results yet.
        """
        if seed is not None:
            seed = check_integer("reset: seed", seed, 0, MAX_SEED)
        if options is not None and not isinstance(options, Mapping):
            raise UsageError(f"reset: options must be a dict or None, got {type(options).__name__}")
        if seed is not None or self._results is None:
            if seed is not None:
                self.scenario = apply_overrides(self.session.scenario, {"seed": seed},
                                                registry=self.session.registry)
            self._new_results()
            self.next_run, self.run = 0, None
            self.first_allocations = {}
        r = self.run
        if r is not None and r.t is None and not r.finished:
            r.advance()  # after an episode's end: on to the next episode's first slot
        if r is None or r.finished or r.t != 0:
            self._start_run()
        self._read(first=True)
        self.cols = [u for u, p in enumerate(self.present.tolist()) if p]
        self.agents = [self.possible_agents[u] for u in self.cols]
        rows, masks, index = list(self.obs.copy()), self.mask_rows, self.mask_index.tolist()
        obs = {a: {"observation": rows[u], "action_mask": masks[index[u]]} for a, u in zip(self.agents, self.cols)}
        if not self.agents:  # no UAV could start (the flight to its region took its energy)
            self._play_out()
        return obs, {a: {} for a in self.agents}

    def _start_run(self) -> None:
        s = self.scenario
        chosen = choose(self.session.registry, s, self.session.source)
        self.run = SteppedRun(s, chosen, self.next_run, self.session.pm.hook, self._results, label=self.label,
                              first_allocations=self.first_allocations)
        self.next_run += 1

    def _new_results(self) -> None:
        sess, s = self.session, self.scenario
        names, plugins, self.label = offered(sess.registry, s, sess.source)  # nothing built: each run builds its own
        res = Results(s, labels=[self.label], columns=COLUMNS + tuple(episode_columns(sess.pm.hook)))
        res.strategies[self.label] = {p: {"name": names[p], "plugin": plugins[p]} for p in names}
        res.strategies[self.label]["mobility"] = {"name": "external", "plugin": "uavsim.env"}
        res.session = sess
        self._results = res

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
        agents = self.agents
        if not agents:
            raise UsageError("step: no live agent: the episode is over, call reset()")
        chosen = self._actions(actions)
        run = self.run
        run.driver.given[0] = chosen
        run.advance()
        end = run.t is None
        self._read(first=False)
        present, rewards = self.present.tolist(), self.rewards.tolist()
        learns = run.batch.slots.learns[0].tolist()
        rows, masks, index = list(self.obs.copy()), self.mask_rows, self.mask_index.tolist()
        cols = self.cols
        if len(cols) < self.uavs:  # some agents have ended: pick the live ones' columns
            present, rewards, learns, rows, index = ([x[u] for u in cols] for x in (present, rewards, learns, rows,
                                                                                    index))
        obs = {a: {"observation": row, "action_mask": masks[k]} for a, row, k in zip(agents, rows, index)}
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
        b, s = self.run.batch, self.run.batch.slots
        observe(s.F, s.B, s.I, b.centre.region, b.centre.relay, b.fleet.joined, b.fleet.failed, self.local, first,
                self.run.driver.reward, s.learns, self.stay_row, self.obs, self.mask_index, self.present,
                self.rewards)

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
        self.run = None


def parallel_env(scenario=None, mode=0, *, runs=None, episodes=None, steps=None, grid=None, regions=None, uavs=None,
                 seed=None, sets: dict | None = None, plugins=()) -> UavEnv:
    """The env of ``scenario`` (a TOML path, a dict or None: the default) in ``mode``.

    The overrides are those of :func:`uavsim.simulate`, checked the same way (a bad one raises
    :class:`uavsim.ScenarioError`; ``sets`` that is no dict or ``plugins`` that is a string,
    :class:`uavsim.UsageError`). The env's moves replace the mode's mobility strategy; every
    other strategy (allocation, relay, reward, disaster model) is the mode's.

    ``step`` raises :class:`uavsim.InvalidAction` for actions that are not a dict, an agent not in
    ``possible_agents``, or an action that is not an integer 0..4 (a float or a bool is refused,
    never rounded); ``reset`` raises :class:`uavsim.UsageError` for a seed that is not an integer
    in 0..2^64-1 or options that are not a dict.
    """
    options = RunOptions(runs=runs, episodes=episodes, steps=steps, grid=grid, regions=regions, uavs=uavs, seed=seed,
                         mode=mode, sets=sets)
    sess = open_session(scenario, options.overrides(), plugins)
    return UavEnv(sess)
