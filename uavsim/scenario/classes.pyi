"""The scenario's classes, for editors and type checkers. Made by ``uavsim.scenario.typed.stub``
from the schema and the shipped plugins' declarations (tests/structure/test_scenario_attributes.py
checks that it is up to date); at run time the classes are made from the same shape."""

from typing import Any

from uavsim.scenario.typed import Modes, Section


class World(Section):
    grid: tuple[int, int]
    regions: tuple[int, int]
    cell_m: float
    h_uav: float
    nodes: str
    pt: tuple[float, float, float] | None
    pr: tuple[float, float, float] | None
    ec: tuple[float, float, float] | None


class Uav(Section):
    count: int
    energy_min: float
    energy_max: float


class Radio(Section):
    p_pt_mw: float
    p_uav_mw: float
    noise_nw: float
    path_loss_exponent: float
    fading: str
    coherence_slots: int
    sensing_link: str
    source: tuple[float, float, float] | None
    p_source_mw: float
    p_uav_ec_mw: float | None
    shadowing_db: float
    shadowing_cells: float
    shadowing_seed: int


class Energy(Section):
    flight_j: float
    move_j: float
    tx_j: float
    depletion: str


class Metrics(Section):
    consumption: str
    lifetime: str


class Priority(Section):
    map: tuple[float, ...] | None


class Learning(Section):
    alpha: float
    gamma: float
    epsilon: float
    epsilon_decay: float
    epsilon_min: float
    tie: str
    beta1: float
    beta2: float
    beta3: float


class Dynamics(Section):
    tau: float
    check_every: int
    speed: float
    w_priority: float
    w_displacement: float
    w_fleet: float


class Disaster(Section):
    model: str | None
    every: int


class Event(Section):
    kind: str | None
    time: int | None
    rate: float | None
    to: tuple[float, float, float] | None
    uav: Any
    cell: Any
    energy: float | None
    map: tuple[float, ...] | None


class Strategies(Section):
    primary_region: str | None
    sensing_regions: str | None
    relay: str | None
    sensing_allocation: str | None
    mobility: str | None
    reward: str | None


class PluginBestSoFar(Section):
    moved_above: float
    stayed_equal: float
    moved_equal: float
    stayed_below: float
    moved_below: float
    stayed_above: float


class PluginBestThroughput(Section):
    pass


class PluginBipartite(Section):
    pass


class PluginConstantDown(Section):
    pass


class PluginConstantLeft(Section):
    pass


class PluginConstantRight(Section):
    pass


class PluginConstantStay(Section):
    pass


class PluginConstantUp(Section):
    pass


class PluginHillClimb(Section):
    pass


class PluginMaxResidualEnergy(Section):
    pass


class PluginNearestReceiver(Section):
    pass


class PluginPluginPolicy(Section):
    name: str


class PluginPolicy(Section):
    path: str
    epsilon: float


class PluginPreference(Section):
    pass


class PluginPriority(Section):
    pass


class PluginQLearning(Section):
    alpha: float
    gamma: float
    epsilon: float
    epsilon_decay: float
    epsilon_min: float
    tie: str


class PluginRandom(Section):
    pass


class PluginRandomWalk(Section):
    pass


class PluginRateChange(Section):
    beta1: float
    beta2: float
    beta3: float


class PluginSerialDictatorship(Section):
    pass


class PluginTeamQLearning(Section):
    max_table_mb: float


class PluginThroughput(Section):
    move_cost: float


class PluginWildfire(Section):
    ignitions: tuple[tuple[int, int], ...] | None
    spread: float
    wind: tuple[float, float] | None
    wind_bias: float
    burn_steps: int
    base: float


class Plugins(Section):
    best_so_far: PluginBestSoFar
    best_throughput: PluginBestThroughput
    bipartite: PluginBipartite
    constant_down: PluginConstantDown
    constant_left: PluginConstantLeft
    constant_right: PluginConstantRight
    constant_stay: PluginConstantStay
    constant_up: PluginConstantUp
    hill_climb: PluginHillClimb
    max_residual_energy: PluginMaxResidualEnergy
    nearest_receiver: PluginNearestReceiver
    plugin_policy: PluginPluginPolicy
    policy: PluginPolicy
    preference: PluginPreference
    priority: PluginPriority
    q_learning: PluginQLearning
    random: PluginRandom
    random_walk: PluginRandomWalk
    rate_change: PluginRateChange
    serial_dictatorship: PluginSerialDictatorship
    team_q_learning: PluginTeamQLearning
    throughput: PluginThroughput
    wildfire: PluginWildfire


class Scenario(Section):
    name: str
    seed: int
    mode: int
    runs: int
    episodes: int
    steps: int
    plugins: tuple[str, ...]
    world: World
    uav: Uav
    radio: Radio
    energy: Energy
    metrics: Metrics
    priority: Priority
    learning: Learning
    dynamics: Dynamics
    disaster: Disaster
    events: tuple[Event, ...]
    strategies: Strategies
    mode_strategies: Modes
    plugin: Plugins
