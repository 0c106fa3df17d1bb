"""The benchmark's tasks and learners, declared once.

Every task is a scenario file (``scenarios/benchmark-*.toml``) chosen so that the oracle, every UAV with a task at
its region's best cell in every slot (:func:`uavsim.paper.bestcell.best_cell_bound`), is well above what mode 0
reaches: a horizon short against the regions' size, or a primary receiver that keeps moving, so that the best cell
of the relay moves with it, or a shadowed terrain whose local maxima stop a greedy climb. The score is
``uavsim compare``'s sum throughput per episode (docs/model.md#metrics).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

#: The score of every task: what ``uavsim compare`` prints as "sum throughput".
SCORE = "sum throughput per episode (bit/s/Hz summed over the UAVs and slots), as uavsim compare prints it"


@dataclass(frozen=True)
class Task:
    """One benchmark entry."""

    name: str
    file: str  #: the scenario file, in the scenarios folder
    reward: str  #: the reward strategy a learner trains on (PPO; the tabular learners keep mode 0's own)
    observation: str  #: what a trained policy sees
    what: str  #: the headroom, in a few words
    eval_episodes: int = 10  #: episodes of each held-out evaluation run
    #: PPO's agent-steps on this task in units of the budget's (``Budget.ppo_timesteps``): a terrain to learn
    #: cell by cell takes more experience than a single peak; the training-cost table shows what each got
    ppo_factor: int = 1


TASKS = (
    Task("short-horizon", "benchmark-short-horizon.toml", "throughput",
         "Q-learning: its cell; PPO: one-hot region, cell and role, energy, last rate, mask (uavsim.env.training.Features)",
         "81x81 grid, 27x27-cell regions, 100 slots an episode: the best cell is up to 26 moves away"),
    Task("short-mission", "benchmark-short-mission.toml", "throughput",
         "Q-learning: its cell; PPO: one-hot region, cell and role, energy, last rate, mask (uavsim.env.training.Features)",
         "the default world (27x27 grid, 9x9-cell regions) with 30 slots an episode"),
    Task("random-nodes", "benchmark-random-nodes.toml", "throughput",
         "Q-learning: its cell; PPO: uavsim.env.training.Features (not where the nodes are: only its last rate)",
         "the short mission with PT, PR and the EC drawn anew with every seed: the best cells lie in other "
         "directions on the held-out topologies"),
    Task("moving-receiver", "benchmark-moving-receiver.toml", "throughput",
         "Q-learning: its cell; PPO: uavsim.env.training.Features (it sees the receiver only through its last rate)",
         "81x81 grid, 3 UAVs, 100 slots an episode; the primary receiver jumps to a random point about every 50 slots: "
         "the relay's best cell moves with it"),
    Task("small-team", "benchmark-small-team.toml", "throughput",
         "Q-learning: its cell; team Q-learning: the cells of all 3 UAVs; PPO: uavsim.env.training.Features",
         "15x15 grid, 5x5-cell regions, 3 UAVs, 8 slots an episode: the best cell may take half the episode to reach, "
         "and one joint table of the fleet (25^3 states x 125 actions) fits"),
    Task("urban-mission", "benchmark-urban-mission.toml", "throughput",
         "Q-learning: its cell; PPO: uavsim.env.training.Features (the terrain only through its last rate)",
         "the short mission over a shadowed terrain (8 dB, correlated over 1.5 cells): several local maxima per "
         "region stop a greedy climb; the terrain is every seed's, so it can be learned", ppo_factor=3),
    Task("urban-horizon", "benchmark-urban-horizon.toml", "throughput",
         "Q-learning: its cell; PPO: uavsim.env.training.Features (the terrain only through its last rate)",
         "the short horizon (81x81 grid, 27x27-cell regions, 100 slots) over a shadowed terrain (8 dB, correlated "
         "over 2 cells): a greedy climb stops at the first local maximum, far from the best cell", ppo_factor=3),
)


@dataclass(frozen=True)
class Learner:
    """A row of the benchmark: ``kind`` says how it is trained (``fixed``: not at all)."""

    name: str
    kind: str  #: "fixed", "q" (per-UAV tables), "team-q" (one joint table), "ppo"
    mobility: str = ""  #: the mobility strategy it runs as


LEARNERS = (
    Learner("random walk", "fixed", "random-walk"),
    *(Learner(f"constant {a}", "fixed", f"constant-{a}") for a in ("up", "down", "left", "right", "stay")),
    Learner("hill-climb", "fixed", "hill-climb"),
    Learner("Q-learning (mode 0)", "q", "q-learning"),
    Learner("team Q-learning", "team-q", "team-q-learning"),
    Learner("PPO (SB3)", "ppo", "plugin-policy"),
)


def scenarios_folder(given: str | None = None) -> Path:
    """Where the task files are: ``given``, else ``./scenarios`` if it holds them, else the checkout's."""
    if given is not None:
        return Path(given)
    here = Path("scenarios")
    if (here / TASKS[0].file).is_file():
        return here
    return Path(__file__).resolve().parents[2] / "scenarios"


def select(names: str | None) -> tuple[Task, ...]:
    """The tasks named in ``names`` (comma-separated; None: all), in the order of :data:`TASKS`.
    Raises ``ValueError`` naming an unknown one."""
    if names is None:
        return TASKS
    wanted = [n.strip() for n in names.split(",") if n.strip()]
    known = {t.name: t for t in TASKS}
    unknown = [n for n in wanted if n not in known]
    if unknown or not wanted:
        raise ValueError(f"unknown task {unknown[0]!r}; the tasks are {', '.join(known)}" if unknown
                         else "expected at least one task name")
    return tuple(t for t in TASKS if t.name in wanted)
