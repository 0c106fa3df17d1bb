"""The registry of the strategies, modes and disaster models offered by the registered plugins, and the choice
of those a scenario runs with.

The types a plugin hands in (:class:`Strategy`, :class:`DisasterModel`) and
what the extension points expect are in :mod:`uavsim.plugin.protocol`. A scenario's
strategies are looked up in three steps, each a function here:
:func:`strategy_names` (the mode's preset and the scenario's ``[strategies]``),
:func:`offered` (with the plugin offering each, and the disaster model) and
:func:`choose` (each factory called once, its result checked against
:data:`FACTORY_RETURNS`). A session (:class:`uavsim.api.Session`) does this once per mode.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, Callable, Mapping, NamedTuple

from uavsim.plugin.errors import ScenarioError, StrategyError, authored
from uavsim.plugin.params import ParameterSet, available
from uavsim.plugin.protocol import EXTENSION_POINTS, POINTS, DisasterModel, ExtensionPoint, Policy, Strategy

class StrategyRegistry:
    """All strategies and mode presets offered by the registered plugins."""

    def __init__(self) -> None:
        self._by_point: dict[str, dict[str, Strategy]] = {p: {} for p in EXTENSION_POINTS}
        self.modes: dict[int, dict[str, str]] = {}
        self.mode_plugin: dict[int, str] = {}
        self.disasters: dict[str, DisasterModel] = {}
        self.policies: dict[str, Policy] = {}  # what plugins registered through uavsim_policies
        self.parameters = ParameterSet()  # what plugins declared through uavsim_addparameters

    def table_names(self) -> set[str]:
        """Names a ``[plugin.NAME]`` table may have: every strategy, disaster model and declaring owner."""
        return ({s.name for s in self} | set(self.disasters) | set(self.parameters.owners))

    def add_disaster(self, model: "DisasterModel") -> None:
        if model.name in self.disasters:
            raise ValueError(f"disaster model {model.name!r} is offered by both "
                             f"{self.disasters[model.name].plugin!r} and {model.plugin!r}")
        self.disasters[model.name] = model

    def add_policy(self, policy: "Policy") -> None:
        if policy.name in self.policies:
            raise ValueError(f"policy {policy.name!r} is registered by both {self.policies[policy.name].plugin!r} "
                             f"and {policy.plugin!r}")
        if not callable(policy.act):
            raise ValueError(f"policy {policy.name!r}: act must be callable, got {type(policy.act).__name__}")
        if policy.observation not in ("dict", "box"):
            raise ValueError(f"policy {policy.name!r}: observation must be 'dict' or 'box', got {policy.observation!r}")
        self.policies[policy.name] = policy

    def disaster(self, name: str) -> "DisasterModel":
        try:
            return self.disasters[name]
        except KeyError:
            raise KeyError(f"no disaster model named {name!r} {available(sorted(self.disasters))}") from None

    def add(self, strategy: Strategy) -> None:
        if strategy.point not in self._by_point:
            raise ValueError(
                f"plugin {strategy.plugin!r} offers strategy {strategy.name!r} for unknown "
                f"extension point {strategy.point!r} (known: {', '.join(EXTENSION_POINTS)})"
            )
        known = self._by_point[strategy.point]
        if strategy.name in known:
            raise ValueError(
                f"strategy {strategy.point}={strategy.name!r} is offered by both "
                f"{known[strategy.name].plugin!r} and {strategy.plugin!r}"
            )
        known[strategy.name] = strategy

    def add_modes(self, modes: dict, plugin: str) -> None:
        for number, preset in modes.items():
            if isinstance(number, bool) or not isinstance(number, int) or not 0 <= number <= 10**6:
                raise ValueError(f"mode {number!r} of {plugin!r} is not an integer in [0, 1e6]")
            if not isinstance(preset, dict) or not all(isinstance(v, str) for v in preset.values()):
                raise ValueError(f"mode {number} of {plugin!r} must map extension points to strategy names")
            if number in self.modes:
                raise ValueError(
                    f"mode {number} is defined by both {self.mode_plugin[number]!r} and {plugin!r}"
                )
            missing = set(EXTENSION_POINTS) - set(preset)
            if missing:
                raise ValueError(f"mode {number} of {plugin!r} names no strategy for {sorted(missing)}")
            self.modes[int(number)] = dict(preset)
            self.mode_plugin[int(number)] = plugin

    def names(self, point: str) -> list[str]:
        return sorted(self._by_point[point])

    def get(self, point: str, name: str) -> Strategy:
        try:
            return self._by_point[point][name]
        except KeyError:
            raise KeyError(
                f"no {point} strategy named {name!r} {available(self.names(point))}"
            ) from None

    def __iter__(self):
        for point in EXTENSION_POINTS:
            for name in sorted(self._by_point[point]):
                yield self._by_point[point][name]


def factory_returns(points: Mapping[str, ExtensionPoint]) -> dict[str, str]:
    """``{point: what its factory must return}`` of a declaration such as :data:`uavsim.plugin.protocol.POINTS`."""
    return {name: p.returns for name, p in points.items()}


#: What each extension point's factory must return (for the one-line message when it does not).
FACTORY_RETURNS = factory_returns(POINTS)
#: The extension points whose factories receive the whole ``[learning]`` table besides their own declared keys.
LEARNING_POINTS = ("mobility", "reward")


@dataclass(frozen=True)
class Chosen:
    """The strategies in force: what each extension point calls, and who offered it."""

    names: dict[str, str]
    plugins: dict[str, str]
    primary_region: Callable
    sensing_regions: Callable
    relay: Callable
    sensing_allocation: Callable
    mobility: Callable
    reward: Callable
    label: str  # the mode number, or "custom" when [strategies] departs from the preset
    disaster: Callable | None = None  # factory of the scenario's disaster model, if any
    policies: Any = None  # the registered uavsim.plugin.protocol.Policy objects, by name (MobilitySpec.policies)


class Offer(NamedTuple):
    """What a scenario asks for, nothing built yet: the strategy at every extension point (and ``"disaster"``,
    the disaster model, if any), the plugin offering each, and the mode label."""

    names: dict[str, str]
    plugins: dict[str, str]
    label: str


def preset(registry: StrategyRegistry, mode: int, source: str = "<scenario>") -> dict[str, str]:
    """The strategy names of ``mode``'s preset, each offered by a loaded plugin; else a :class:`ScenarioError`
    (key ``mode``)."""
    if mode not in registry.modes:
        raise ScenarioError(source, "mode", f"mode {mode} is not defined by any plugin {available(sorted(registry.modes))}")
    names = registry.modes[mode]
    for point in EXTENSION_POINTS:
        if names[point] not in registry.names(point):
            # A plugin's mode may name a strategy that no loaded plugin offers.
            raise ScenarioError(source, "mode", f"mode {mode} (from plugin {registry.mode_plugin[mode]!r}) names "
                                f"{point} strategy {names[point]!r}, which no loaded plugin offers "
                                + available(registry.names(point)))
    return names


def strategy_names(registry: StrategyRegistry, s, source: str = "<scenario>") -> tuple[dict, str]:
    """The strategy name for every extension point, and the mode label."""
    mode_preset = preset(registry, s.mode, source)
    names = dict(mode_preset)
    # [strategies] in every mode, then [mode_strategies.N] in mode N (checked by the schema)
    mine = s.mode_strategies.of(s.mode)
    chosen = {**{p: n for p, n in s.strategies.items() if n is not None},
              **dict(mine.items() if mine is not None else ())}
    for point, name in chosen.items():
        if name not in registry.names(point):
            raise ScenarioError(source, f"strategies.{point}",
                                f"no strategy named {name!r} {available(registry.names(point))}")
        names[point] = name
    return names, (str(s.mode) if names == mode_preset else "custom")


def offered(registry: StrategyRegistry, s, source: str = "<scenario>") -> Offer:
    """The :class:`Offer` of the strategies the scenario asks for, without building any."""
    names, label = strategy_names(registry, s, source)
    plugins = {point: registry.get(point, names[point]).plugin for point in EXTENSION_POINTS}
    model = s.disaster.model
    if model is not None:
        if model not in registry.disasters:
            raise ScenarioError(source, "disaster.model",
                                f"no disaster model named {model!r} {available(sorted(registry.disasters))}")
        names["disaster"], plugins["disaster"] = model, registry.disasters[model].plugin
    return Offer(names, plugins, label)


def parameters_for(registry: StrategyRegistry, name: str, s, learning: bool) -> dict:
    """What the factory of strategy ``name`` receives: its declared defaults, then (for the learning
    strategies) the whole ``[learning]`` table, then its own ``[plugin.NAME]`` table.

    A key the strategy declares for itself alone (not ``shared="learning"``) keeps its own default:
    ``learning.epsilon`` (Q-learning's exploration) is not the ``policy`` strategy's ``epsilon``."""
    keys = registry.parameters.owners.get(name, {})
    params = {k: copy.deepcopy(spec.default) for k, spec in keys.items()}
    shared = s.learning.to_dict()  # plain values (lists, not tuples), as the factories always received them
    if learning:
        params.update({k: v for k, v in shared.items() if k not in keys or keys[k].shared == "learning"})
    else:
        params.update({k: v for k, v in shared.items() if k in keys and keys[k].shared == "learning"})
    params.update(s.plugin.table(name).to_dict() if name in s.plugin else {})
    return params


def choose(registry: StrategyRegistry, s, source: str = "<scenario>", offer: Offer | None = None) -> Chosen:
    """Instantiate the strategies the scenario asks for (each factory called once); ``offer``, if given, is
    :func:`offered`'s answer for ``s``, not looked up again."""
    names, plugins, label = offer if offer is not None else offered(registry, s, source)
    names = dict(names)
    impl = {}
    for point in EXTENSION_POINTS:
        strat = registry.get(point, names[point])
        # Declared defaults, then (mobility, reward) the [learning] table, then [plugin.NAME].
        params = parameters_for(registry, names[point], s, learning=point in LEARNING_POINTS)
        impl[point] = authored(strat.plugin, f"{point} strategy {names[point]!r}", "factory(params)", strat.factory,
                               params)
        # A reward with memory through an episode is an object with begin_episode (uavsim.plugin.protocol).
        stateful = point == "reward" and callable(getattr(impl[point], "begin_episode", None))
        if not callable(impl[point]) and not stateful:
            raise StrategyError(f"plugin {strat.plugin!r}: {point} strategy {names[point]!r}: factory(params) returned "
                                f"a {type(impl[point]).__name__}, which is not callable; "
                                + FACTORY_RETURNS[point])
    if "disaster" in names:
        impl["disaster"] = registry.disaster(names["disaster"]).factory
    return Chosen(names=names, plugins=dict(plugins), label=label, policies=dict(registry.policies), **impl)
