"""A trained policy back in the simulator: the mobility strategy ``policy``, and mode 5 that uses it.

A policy learnt elsewhere (through :mod:`uavsim.env`, or by any other learner) is a
``.npz`` archive (``numpy.savez``) with:

``index``
    a string: ``"region"`` (one table per region: a UAV uses the table of the
    region it serves, so the relay uses the primary region's) or ``"uav"``
    (one table per UAV column, joiners included);
``q`` *or* ``actions`` (exactly one)
    ``q``: float ``(K, S, 5)`` Q-values; a UAV takes the best action available
    in its state, ties broken uniformly (eq:epsgreedy with the run's mobility
    stream, as Q-learning does). ``actions``: int ``(K, S)``, the action of each
    state (0 UP, 1 DOWN, 2 LEFT, 3 RIGHT, 4 STAY); one that would leave the
    region is taken as Stay.

``K`` is the number of regions or UAV columns, ``S = R1 * R2`` the cells of a
region (state ``s = lx * R2 + ly``). With ``plugin.policy.epsilon > 0`` the UAV
explores: with that probability it takes a uniformly random available action.
The policy does not learn. The file is read and checked when the scenario is
(``uavsim validate`` too); a bad one is refused with one line.
"""

from __future__ import annotations

import hashlib
import zipfile
from pathlib import Path

import numba
import numpy as np

from uavsim import STAY, Kernel, ScenarioError, Strategy, UntrustedFile, hookimpl, npz_headers, read_npz, show, uav_columns
from uavsim.scenario.schema import Scenario

from .modes import MODES
from .qlearning import epsilon_greedy, greedy_first, q_tables

NAME = "policy"
#: The mode preset of a trained policy: the proposed allocation (mode 0) with the policy's moves.
MODE = 5
INDEXES = ("region", "uav")
#: A path in a message is cut after this many characters (a flood of text is no message).
PATH_SHOWN = 300
#: The largest policy file read (a policy of 1,024 regions of 32 x 32 cells is 42 MB).
MAX_BYTES = 1 << 30


class PolicyFileError(ValueError):
    """A policy file that cannot be used; the message says why, on one line."""


def region_shape(s: Scenario) -> tuple[int, int]:
    (l1, l2), (mx, my) = s.world.grid, s.world.regions
    return l1 // mx, l2 // my


def read(path: str, shape: tuple[int, int], regions: int | None, uavs: int) -> tuple[np.ndarray, str]:
    """``(q, index)`` of the policy file ``path``, for regions of ``shape`` cells: ``q`` float ``(K, S, 5)``.

    ``regions`` is the number of regions a region-indexed file must have (None: any).

    An ``actions`` table becomes Q-values 1 at its action (Stay where it would leave the region), 0 elsewhere.
    Raises :class:`PolicyFileError`.
    """
    p = Path(path)
    if not p.exists():
        raise PolicyFileError(f"{show(path, PATH_SHOWN)}: no such file")
    if not p.is_file():
        raise PolicyFileError(f"{show(path, PATH_SHOWN)}: not a regular file")
    if p.stat().st_size > MAX_BYTES:
        raise PolicyFileError(f"{show(path, PATH_SHOWN)}: larger than {MAX_BYTES >> 20} MiB: not a policy file")
    if not zipfile.is_zipfile(p):
        raise PolicyFileError(f"{show(path, PATH_SHOWN)}: not a .npz archive (write it with numpy.savez)")
    # Shapes and sizes come from the zip's directory and the arrays' headers: nothing is inflated before they
    # are checked (a header may declare terabytes).
    try:
        headers = npz_headers(p, MAX_BYTES)
    except UntrustedFile as exc:
        raise PolicyFileError(f"{show(path, PATH_SHOWN)}: {exc}") from None
    unknown = sorted(set(headers) - {"index", "q", "actions"})
    if unknown:
        raise PolicyFileError(f"{show(path, PATH_SHOWN)}: unknown array {unknown[0]!r} (a policy holds 'index' and 'q' or 'actions')")
    tables = [k for k in ("q", "actions") if k in headers]
    if len(tables) != 1:
        raise PolicyFileError(f"{show(path, PATH_SHOWN)}: needs exactly one of 'q' (Q-values) or 'actions' (an action per state)")
    name = tables[0]
    if "index" not in headers or headers["index"][0] != () or headers["index"][1].kind != "U" \
            or headers["index"][1].itemsize > 64:
        raise PolicyFileError(f"{show(path, PATH_SHOWN)}: 'index' must be the string 'region' or 'uav'")
    r1, r2 = shape
    states = r1 * r2
    declared, dtype = headers[name]
    try:
        index = read_npz(p, ["index"], MAX_BYTES)["index"]
    except UntrustedFile as exc:
        raise PolicyFileError(f"{show(path, PATH_SHOWN)}: {exc}") from None
    if str(index) not in INDEXES:
        raise PolicyFileError(f"{show(path, PATH_SHOWN)}: 'index' must be the string 'region' or 'uav'")
    index = str(index)
    count = uavs if index == "uav" else regions if regions is not None else declared[0] if len(declared) else 0
    what = f"{count} regions" if index == "region" else f"{count} UAVs"
    want = (count, states, 5) if name == "q" else (count, states)
    kinds = "f" if name == "q" else "iu"
    if dtype.kind not in kinds:
        raise PolicyFileError(f"{show(path, PATH_SHOWN)}: {name!r} must hold {'floats' if name == 'q' else 'integers'}, "
                              f"got {dtype}")
    if len(declared) != len(want) or (name == "q" and declared[2] != 5):
        raise PolicyFileError(f"{show(path, PATH_SHOWN)}: {name!r} has shape {declared}; expected {want} "
                              f"({what} x {states} states{' x 5 actions' if name == 'q' else ''})")
    if declared[1] != states:
        raise PolicyFileError(f"{show(path, PATH_SHOWN)}: {name!r} has {declared[1]} states per table; the scenario's regions "
                              f"have {r1}x{r2} = {states} cells")
    if declared[0] != count:
        raise PolicyFileError(f"{show(path, PATH_SHOWN)}: {name!r} has {declared[0]} tables; index {index!r} needs one per "
                              f"{'region' if index == 'region' else 'UAV'}: {count}")
    try:
        table = read_npz(p, [name], MAX_BYTES)[name]
    except UntrustedFile as exc:
        raise PolicyFileError(f"{show(path, PATH_SHOWN)}: {exc}") from None
    if name == "q" and not np.isfinite(table).all():
        raise PolicyFileError(f"{show(path, PATH_SHOWN)}: 'q' holds a value that is not finite")
    if name == "actions" and ((table < 0) | (table > STAY)).any():
        bad = int(table[(table < 0) | (table > STAY)][0])
        raise PolicyFileError(f"{show(path, PATH_SHOWN)}: 'actions' holds {bad}, outside 0..4 (UP, DOWN, LEFT, RIGHT, STAY)")
    return table, index


def q_values(table: np.ndarray, available: np.ndarray) -> np.ndarray:
    """The Q-values ``(K, S, 5)`` of a policy file's table: ``q`` itself, or for ``actions`` 1 at the action
    (at Stay where it would leave the region, ``available[s, a]`` false) and 0 elsewhere."""
    if table.ndim == 3:
        return table.astype(np.float64)
    actions = table.astype(np.int64)
    chosen = np.where(available[np.arange(actions.shape[1]), actions], actions, STAY)
    q = np.zeros(actions.shape + (5,))
    np.put_along_axis(q, chosen[..., None], 1.0, axis=2)
    return q


@numba.njit(cache=True, nogil=True)
def greedy_next(T, t, state, action, reward, next_state, mask, alive):
    """The fast path: nothing to learn, then the (epsilon-)greedy actions of slot ``t + 1``."""
    epsilon_greedy(T, next_state, t + 1)
    return T.out


class Policy:
    """A fixed tabular policy for every UAV of every lane (see the module doc)."""

    def __init__(self, spec, table: np.ndarray, index: str, epsilon: float) -> None:
        tables = q_values(table, spec.available)
        self.spec, self.tables, self.index, self.epsilon = spec, tables, index, float(epsilon)
        self.q = np.zeros((spec.lanes, spec.uavs, spec.available.shape[0], 5))
        if index == "uav":
            self.q[:] = tables[None, :spec.uavs]
        self.actions = np.zeros((spec.lanes, spec.uavs), dtype=np.int64)
        self.u = np.zeros((spec.lanes, 0, spec.uavs))  # no slot drawn before the first episode
        self.bind()

    def bind(self) -> None:
        """q-learning's kernel bundle for this policy, made again when ``u`` is replaced: ties uniform
        (docs/model.md#learning), nothing learnt (``alpha``, ``gamma`` unused)."""
        self.bundle = q_tables(q=self.q, available=self.spec.available, u=self.u, epsilon=self.epsilon,
                               tie_first=False, out=self.actions, alpha=0.0, gamma=0.0)

    def allocate(self, region) -> None:
        if self.index == "region":
            region = np.asarray(region)
            self.q[:] = np.where((region >= 0)[..., None, None], self.tables[np.maximum(region, 0)], 0.0)

    def begin_episode(self, episode, streams, steps) -> None:
        u = streams.uniform(steps, self.spec.uavs, out=self.u)
        if u is not self.u:  # else refilled in place: the bundle holds it already
            self.u = u
            self.bind()

    def act(self, t, state, alive):
        epsilon_greedy(self.bundle, state, t)
        return self.actions

    def learn(self, t, state, action, reward, next_state, mask) -> None:
        pass  # a trained policy is evaluated, not trained further

    def kernel(self) -> Kernel:
        return Kernel(greedy_next, (self.bundle,))

    def greedy(self, state):
        return greedy_first(self.q, self.spec.available, np.asarray(state, dtype=np.int64),
                            np.zeros(np.shape(state), dtype=np.int64))


#: The SHA-256 of each policy file when the scenario was checked (worker processes inherit it): a batch that
#: finds another file there refuses it, rather than run with a policy the command did not check.
CHECKED: dict[str, tuple[str, str]] = {}  # path -> (SHA-256, the scenario's source)


def sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


NO_PATH = "the policy strategy needs a policy file: set plugin.policy.path (a .npz, see docs/howto/train-agent.md#mode-5)"


def make(params):
    path = params["path"]
    if not path:  # a mode compared with --modes 5 without a file (a scenario that names it is refused earlier)
        raise ScenarioError("<scenario>", "plugin.policy.path", NO_PATH)

    def build(spec):
        # The file was checked against the scenario by uavsim_configure; read it for this batch, and make sure it
        # is still that file (one run must not use two policies).
        try:
            table, index = read(path, spec.region_shape, None, spec.uavs)
            if path in CHECKED and sha256(path) != CHECKED[path][0]:
                raise PolicyFileError(f"{show(path, PATH_SHOWN)}: a valid policy, but not the one checked when the "
                                      "command started")
        except (PolicyFileError, OSError) as exc:
            raise ScenarioError(CHECKED.get(path, ("", "<scenario>"))[1], "plugin.policy.path",
                                f"the policy file changed during the run: "
                                f"{exc}; put the checked file back (finished runs are kept)") from None
        return Policy(spec, table, index, params["epsilon"])

    return build


def uses_policy(s: Scenario) -> bool:
    return s.strategies.mobility == NAME or (s.mode == MODE and s.strategies.mobility is None)


@hookimpl
def uavsim_configure(scenario, source):
    path = scenario.plugin.table(NAME).path
    if not path:
        if uses_policy(scenario):
            raise ScenarioError(source, "plugin.policy.path", NO_PATH)
        return
    m = scenario.world.regions
    try:
        read(path, region_shape(scenario), m[0] * m[1], uav_columns(scenario))
        CHECKED[path] = (sha256(path), source)
    except (PolicyFileError, OSError) as exc:
        raise ScenarioError(source, "plugin.policy.path", str(exc)) from None


@hookimpl
def uavsim_addparameters(parameters):
    parameters.add(NAME, "path", "str", "", "the trained policy, a .npz file (relative to the working directory)",
                   max_items=4096)
    parameters.add(NAME, "epsilon", "float", 0.0, "probability of a uniformly random available action instead",
                   low=0, high=1, interval=True)


@hookimpl
def uavsim_strategies():
    return [Strategy("mobility", NAME, make, "a trained tabular policy or Q-table from plugin.policy.path, greedy "
                     "(plugin.policy.epsilon explores)")]


@hookimpl
def uavsim_modes():
    return {MODE: {**MODES[0], "mobility": NAME}}
