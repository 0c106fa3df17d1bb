"""The registry of the strategies, modes and disaster models offered by the registered plugins.

The types a plugin hands in (:class:`Strategy`, :class:`DisasterModel`) and
what the extension points expect are in :mod:`uavsim.plugin.protocol`.
"""

from __future__ import annotations

from uavsim.plugin.params import ParameterSet, available
from uavsim.plugin.protocol import EXTENSION_POINTS, DisasterModel, Policy, Strategy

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
