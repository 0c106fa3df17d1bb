"""What ``uavsim reproduce`` makes and what its figures and report read: the scales, the paper's
reference numbers, the list of figures, and the :class:`Reproduction` itself."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from uavsim.io.results import Results
from uavsim.paper.bestcell import BestCellObserver
from uavsim.scenario.schema import Scenario


@dataclass(frozen=True)
class Scale:
    name: str
    runs: int
    episodes: int
    steps: int
    table_quick: bool  # the Table at 2 runs x 4 episodes per column instead of 20 x 40


SCALES = {
    "paper": Scale("paper", 20, 40, 6000, False),
    "quick": Scale("quick", 5, 40, 6000, True),
}
#: The paper's Part-1/Part-2 setting (docs/model.md#runs) and its topology figure's setting (64x64, 16 regions).
PART1_WORLD = {"grid": 81, "regions": 9}
TOPOLOGY_WORLD = {"grid": 64, "regions": 16}
MODES = ("0", "1", "2", "3", "4")
#: The paper's Table rows "# of States" and "Q-Table Size" (tab:sim), to compare ours with.
PAPER_STATES = (9, 16, 81, 16, 64, 16, 64, 256, 81, 729)
PAPER_QTABLE = (45, 80, 405, 80, 320, 80, 320, 1280, 405, 3645)
ACTIONS = 5

#: Every figure: stem -> title. Order = order in the report.
FIGURES = {
    "topology_3d": "3-D topology before region assignment",
    "topology_2d_before": "2-D topology before region assignment",
    "topology_2d_after": "2-D topology after region assignment",
    "part1_sum_throughput": "Part-1: normalised sum throughput",
    "part1_reward": "Part-1: accumulated reward per UAV",
    "part1_moves": "Part-1: moves per UAV",
    "part1_lifetime": "Part-1: lifetime (successful transmissions) per UAV",
    "part1_consumption_rate": "Part-1: energy consumption rate per UAV",
    "part2_sum_throughput": "Part-2: sum throughput per mode",
    "part2_network_lifetime": "Part-2: network lifetime (the relay's) per mode",
    "part2_consumption_rate": "Part-2: energy consumption rate per mode",
    "beyond_best_cell_share": "Beyond the paper: greedy policy at the best cell",
    "beyond_best_cell_gap": "Beyond the paper: throughput gap to the best cells",
    "part1_profiles_sum_throughput": "Part-1 under three rule sets: normalised sum throughput",
    "part1_profiles_reward": "Part-1 under three rule sets: accumulated reward",
    "part1_profiles_moves": "Part-1 under three rule sets: moves",
    "part1_profiles_lifetime": "Part-1 under three rule sets: lifetime",
}


@dataclass
class Reproduction:
    """Everything the figures and the report are made from."""

    scale: Scale
    scenario: Scenario  # Part-1/Part-2 scenario, resolved
    results: Results  # modes 0..4, runs x episodes x UAVs
    best: BestCellObserver  # greedy check of mode 0
    table: list[dict]
    topology: dict  # the paper's topology figure: 64x64, 16 regions
    stages: dict = field(default_factory=dict)
    wall_s: float = 0.0
    machine: str = ""
    files: list[str] = field(default_factory=list)
    sensitivity: object = None  # uavsim.paper.sensitivity.Sensitivity: the paper's open choices
    scalability: dict = field(default_factory=dict)  # uavsim.paper.scalability.run
    judged: dict = field(default_factory=dict)  # (claim key, profile) -> uavsim.paper.verdicts.Judgement
    topologies: object = None  # uavsim.paper.topologies.Across: within one topology and across K (--topologies)


def relay_of(res: Results, label: str = "0") -> np.ndarray:
    """The relay UAV of every run ``(runs,)`` (the allocation is per run and fixed over its episodes)."""
    role = res.column("role", label)
    return np.argmax(role[:, 0, :] == "relay", axis=1)


def uav_labels(res: Results, label: str = "0") -> list[str]:
    relay = relay_of(res, label)
    runs = len(relay)
    out = []
    for u in range(res.column("throughput", label).shape[2]):
        n = int((relay == u).sum())
        out.append(f"UAV {u}" + ("" if n == 0 else " (relay)" if n == runs else f" (relay in {n}/{runs} runs)"))
    return out


def normalised_sum_throughput(rep: Reproduction) -> np.ndarray:
    """``(runs, episodes)``: sum throughput over the best-cell bound ``T * sum_i max_s map_i(s)``."""
    thr = rep.results.column("throughput", "0").sum(axis=2)
    bound = rep.scenario.steps * rep.best.array("0", "best_rate").sum(axis=2)
    return thr / bound
