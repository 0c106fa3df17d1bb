"""R runs of one scenario stepped together, on the engine's lanes: a Gymnasium ``VectorEnv`` of multi-agent runs.

>>> from uavsim.env import vector_env
>>> venv = vector_env(num_envs=16, observation="box", normalize=True, steps=50)
>>> obs, infos = venv.reset(seed=1)                      # (16, 5, 12)
>>> obs, rewards, terminations, truncations, infos = venv.step(venv.action_space.sample())

Sub-env ``i`` is run ``first + i`` of the scenario, one lane of one
:class:`uavsim.engine.stepping.SteppedRun`: one ``step`` is one SimPy slot for every
lane, the engine's batch (``uavsim run`` simulates its runs the same way). The
arrays are ``(R, N, ...)``: ``N`` UAV columns per run (every UAV that can ever
exist), actions int ``(R, N)`` (``Discrete(5)`` each; out of region: Stay),
rewards, ``terminations`` and ``truncations`` ``(R, N)``. Lane ``i`` gives the same
trajectories as ``parallel_env(...)`` reset with the same seed and
``options={"run": first + i}``, driven with the same actions (a test shows it).

Conventions (Gymnasium ``VectorEnv``, ``autoreset_mode`` ``SAME_STEP``):

* the topology is the scenario seed's, shared by the lanes (they are runs of one
  scenario); ``reset(seed=S)`` sets that seed and starts at run 0, so lane ``i`` is run ``i``;
* a UAV that terminates (depleted, failed) has ``terminations`` true from that
  step to the episode's end, zero observations (Stay only in the mask: SuperSuit's
  black death) and reward 0 after it; ``infos["active"]`` ``(R, N)`` says which
  UAV columns are agents now (PettingZoo's ``agents``), ``infos["learns"]`` which
  steps are transitions to learn from;
* every lane's episode has the same ``steps`` slots, so the lanes end together:
  at the last slot, live UAVs are truncated and the step returns the next
  episode's first observations, with the last ones in ``infos["final_obs"]``
  (and the next R runs after the scenario's ``episodes``). A lane whose UAVs all
  terminated earlier waits for that end (its rows stay terminated).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from uavsim.extras import install_hint

try:
    import gymnasium
    from gymnasium import spaces
    from gymnasium.vector.utils import batch_space
except ImportError as exc:  # the optional extra is missing: say which
    raise ImportError(f"uavsim.env.vector needs Gymnasium: {install_hint('rl')} ({exc})") from None

from uavsim.api import open_session
from uavsim.env.parallel import check_open, new_results, refuse_running_copy
from uavsim.plugin.errors import InvalidAction, UsageError, check_integer
from uavsim.scenario.options import RunOptions
from uavsim.scenario.schema import MAX_SEED, apply_overrides, uav_columns
from uavsim.engine.observations import ObservationModel, Reader, settle, step_arrays
from uavsim.physics.topology import STAY
from uavsim.engine.stepping import SteppedRun

try:
    AUTORESET = {"autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP}
except AttributeError:  # Gymnasium < 1.1 names no modes
    AUTORESET = {}


class VectorUavEnv(gymnasium.vector.VectorEnv):
    """R runs as one vector env (see the module doc); build it with :func:`vector_env`."""

    metadata = {"render_modes": [], **AUTORESET}

    def __init__(self, session, num_envs: int, observation: str = "dict", normalize: bool = False) -> None:
        R = check_integer("vector_env: num_envs", num_envs, 1)
        from uavsim.scenario.budget import check_vector

        check_vector(session.scenario, session.source, R)  # R lanes of one batch: refused before any is allocated
        self.session = session
        self.scenario = s = session.scenario
        self.num_envs = R
        self.uavs = N = uav_columns(s)
        self.model = model = ObservationModel(s, observation, normalize)
        self.possible_agents = [f"uav_{u}" for u in range(N)]
        one = model.space  # one agent's space
        if isinstance(one, spaces.Dict):
            self.single_observation_space = spaces.Dict({k: batch_space(v, N) for k, v in one.spaces.items()})
        else:
            self.single_observation_space = batch_space(one, N)
        self.single_action_space = spaces.MultiDiscrete(np.full(N, 5, dtype=np.int64))
        self.observation_space = batch_space(self.single_observation_space, R)
        self.action_space = batch_space(self.single_action_space, R)
        self.agent_observation_space, self.agent_action_space = one, spaces.Discrete(5)
        self.reader = r = Reader(model, R, N)  # the buffers the engine's arrays are read into, every step
        self.obs, self.mask_index, self.present, self.rewards = r.obs, r.mask_row, r.present, r.rewards
        self.ended = np.zeros((R, N), dtype=np.bool_)  # terminated during this episode
        # settle's outputs of a step, written in place and handed out as copies
        self._out, self._outputs = model.step_outputs((R, N), self.ended)
        self._step = self._stepped = None  # settle's bundle, and the reader's bundle it was made with
        self.actions = np.full((R, N), STAY, dtype=np.int64)
        self.run = None
        self.next_run = 0
        self._results = None
        self.first_allocations: dict = {}
        self.render_mode = None  # render a run with parallel_env(render_mode=...): lanes are not drawn
        self.closed = False

    # -- episodes --
    def reset(self, seed=None, options=None):
        """The next episode of every lane; with ``seed`` afresh at runs ``0 .. R-1`` of that scenario seed.

        ``options={"run": k}``: lanes are runs ``k .. k+R-1``. ``seed`` may be an int, or a list of R
        equal ints (the lanes share one topology: one scenario seed); each an integer in 0..2^64-1, else
        :class:`uavsim.UsageError` (as for options that are not a dict, or an ``options["run"]`` below 0, or
        after ``close()``).
        """
        check_open(self, "reset")
        if isinstance(seed, (list, tuple, np.ndarray)):
            seeds = {check_integer("reset: seed", x, 0, MAX_SEED) for x in seed if x is not None}
            if len(seeds) > 1:
                raise UsageError("reset: the lanes are runs of one scenario and share its topology: give one seed, "
                                 f"not {sorted(seeds)} (use separate vector envs for other topologies)")
            seed = seeds.pop() if seeds else None
        elif seed is not None:
            seed = check_integer("reset: seed", seed, 0, MAX_SEED)
        if options is not None and not isinstance(options, Mapping):
            raise UsageError(f"reset: options must be a dict or None, got {type(options).__name__}")
        run = None if not options or options.get("run") is None else check_integer("reset: options['run']",
                                                                                   options["run"], 0)
        # Gymnasium's convention: reset(seed=S) seeds the env's np_random (which uavsim does not draw from; its
        # streams come from the scenario seed), so that Gymnasium's reset checks apply to this env.
        super().reset(seed=seed)
        if seed is not None or self._results is None:
            if seed is not None:
                self.scenario = apply_overrides(self.session.scenario, {"seed": seed},
                                                registry=self.session.registry)
            self.label, self._results = new_results(self.session, self.scenario, "uavsim.vector")
            self.next_run, self.run = 0, None
            self.first_allocations = {}
        if run is not None:
            self.next_run, self.run = run, None
        self._next_episode()
        obs, info = self._begin()
        return obs, info

    def _next_episode(self) -> None:
        """Go on to the next episode's first slot: of this batch of runs, or of the next R runs."""
        r = self.run
        if r is not None and r.t is None and not r.finished:
            r.advance()
        if r is None or r.finished or r.t != 0:
            chosen = self.session.strategies(self.scenario)  # the factories ran once; each batch builds its agents
            runs = list(range(self.next_run, self.next_run + self.num_envs))
            self.run = SteppedRun(self.scenario, chosen, runs, self.session.pm.hook, self._results, label=self.label,
                                  first_allocations=self.first_allocations)
            self.next_run += self.num_envs

    def _begin(self):
        """The first observations of an episode (and the play-out of lanes where no UAV could start)."""
        self._read(first=True)
        obs, _, _, _, active, _ = self._settle(begin=True, end=False)
        if not active.any():
            self._play_out()
        return obs, {"active": active}

    def __getstate__(self) -> dict:
        refuse_running_copy(self, "vector env")
        # Pickled without settle's bundle (a structref cannot be pickled): a copy makes it again.
        return {**self.__dict__, "_step": None, "_stepped": None}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        # settle's outputs are views of one array, and numpy pickles a view as a copy of its own: made again.
        self._out, self._outputs = self.model.step_outputs((self.num_envs, self.uavs), self.ended)

    def _settle(self, begin: bool, end: bool):
        """``(obs, rewards, terminations, truncations, active, learns)`` of the step just read (fresh arrays)."""
        if self._stepped is not self.reader.arrays:  # a new batch of runs: bundle its reading anew
            self._stepped = self.reader.arrays
            self._step = step_arrays(self._stepped, self.model.arrays, self._outputs)
        settle(self._step, begin, end)
        x = self._outputs
        return (self.model.fresh(self._out), x["rewards"].copy(), x["terminations"].copy(), x["truncations"].copy(),
                x["active"].copy(), x["learnt"].copy())

    def step(self, actions):
        check_open(self, "step")
        if self.run is None:
            raise UsageError("step: step() before reset()")
        if actions is None or isinstance(actions, Mapping):
            raise InvalidAction(f"step: actions must be an integer array (num_envs, uavs), got {type(actions).__name__}")
        given = np.asarray(actions)
        if given.shape != (self.num_envs, self.uavs):
            raise InvalidAction(f"step: actions must have shape (num_envs, uavs) = ({self.num_envs}, {self.uavs}), "
                                f"got {given.shape}")
        if given.dtype.kind not in "iu":  # nothing is rounded: floats (even 2.0), bools and objects are refused
            raise InvalidAction(f"step: actions must be integers of Discrete(5) (0 UP, 1 DOWN, 2 LEFT, 3 RIGHT, "
                                f"4 STAY), got dtype {given.dtype}")
        low, high = given.min(), given.max()
        if low < 0 or high > STAY:
            raise InvalidAction("step: actions must be in Discrete(5) (0 UP, 1 DOWN, 2 LEFT, 3 RIGHT, 4 STAY), got "
                                f"{int(low) if low < 0 else int(high)}")
        run = self.run
        run.driver.given[:] = given
        run.advance()
        end = run.t is None
        self._read(first=False)
        obs, rewards, terminations, truncations, active, learns = self._settle(begin=False, end=end)
        info = {"active": active, "learns": learns}
        if not end and not active.any():  # every UAV of every lane has terminated: the episode ends at once
            self._play_out()
            end = True
        if end:  # every lane's episode ends at this slot: on to the next (SAME_STEP autoreset)
            info["final_obs"] = obs
            self._next_episode()
            obs, begin = self._begin()
            info["active"] = begin["active"]
        return obs, rewards, terminations, truncations, info

    def _play_out(self) -> None:
        run = self.run
        run.driver.given[:] = STAY
        while run.t is not None:
            run.advance()

    def _read(self, first: bool) -> None:
        self.reader.read(self.run.batch, first, self.run.driver.reward)

    # -- what else a VectorEnv offers --
    def results(self):
        """The episodes finished since the last seeded reset, every lane's, as ``uavsim run`` records them."""
        if self._results is None:
            self.label, self._results = new_results(self.session, self.scenario, "uavsim.vector")
        return self._results

    @property
    def view(self):
        """The read-only :class:`uavsim.plugin.protocol.BatchView` of the current batch of runs."""
        return self.run.batch.view

    def agents(self):
        """This vector env as a Gymnasium ``VectorEnv`` of ``R * N`` single agents, one per UAV of each run
        (:class:`uavsim.env.agentvector.AgentVectorEnv`: what ``gymnasium.make_vec("uavsim/SingleUav-v0")`` returns)."""
        from uavsim.env.agentvector import AgentVectorEnv

        return AgentVectorEnv(self)

    def sb3(self):
        """This vector env as a Stable-Baselines3 ``VecEnv`` of ``R * N`` single agents sharing one policy
        (:class:`uavsim.env.sb3.SharedPolicyVecEnv`; needs stable-baselines3)."""
        from uavsim.env.sb3 import SharedPolicyVecEnv

        return SharedPolicyVecEnv(self)

    def close_extras(self, **kwargs) -> None:
        self.run = None


def vector_env(num_envs: int = 16, scenario=None, mode=0, *, episodes=None, steps=None, grid=None, regions=None,
               uavs=None, seed=None, sets: dict | None = None, plugins=(), observation: str = "dict",
               normalize: bool = False) -> VectorUavEnv:
    """``num_envs`` runs of ``scenario`` in ``mode`` as one :class:`VectorUavEnv` (overrides as :func:`uavsim.env.parallel_env`,
    checked the same way; ``step`` raises :class:`uavsim.InvalidAction` for actions that are not an integer array of
    shape ``(num_envs, uavs)`` in 0..4)."""
    sess = open_session(scenario, RunOptions.of(locals()).overrides(), plugins)
    return VectorUavEnv(sess, num_envs, observation, normalize)
