"""Load time of the typed scenario: the validator, then frozen dataclasses (uavsim) or pydantic v2 models.

Run: python docs/measurements/scenario_load.py  (pydantic installed only for this measurement)
Prints one Markdown row per scenario: the median of 200 loads, in milliseconds.
"""

import statistics
import time
import tomllib
from pathlib import Path

import pydantic

from uavsim.plugin.manager import build_registry, make_plugin_manager
from uavsim.scenario import schema
from uavsim.scenario.typed import TYPES, attribute

ROOT = Path(__file__).resolve().parents[2]
REGISTRY = build_registry(make_plugin_manager([]))


def pydantic_model(shape):
    """A frozen pydantic v2 model of one table shape (the same shapes the dataclasses are made from)."""
    name, items = shape
    if name == "*modes":
        return dict[str, pydantic_model(items)]
    fields = {}
    for key, sub, default in items:
        if isinstance(sub, tuple) and sub[0] == "*list":
            kind = tuple[pydantic_model(sub[1]), ...]
        elif isinstance(sub, tuple):
            kind = pydantic_model(sub)
        else:
            kind = TYPES.get(sub, object) | None
        fields[attribute(key)] = (
            kind, pydantic.Field(default=default, alias=key))
    return pydantic.create_model(name.lstrip("*"), __config__=pydantic.ConfigDict(frozen=True), **fields)


MODEL = pydantic_model(schema.shape(REGISTRY))


def plain(given, source):
    """The validator alone, as before: the checked plain dict (the shape of the typed object inside)."""
    s = schema.defaults()
    schema._merge(schema.SCHEMA, s, given, source, leaves=schema._all_leaves(REGISTRY))
    schema.check_parameters(s, source, REGISTRY)
    schema._check_whole(s, source)
    schema.check_events(s, source)
    schema.check_mode_strategies(s, source, REGISTRY)
    return s


def median_ms(fn, n=200):
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000 * statistics.median(times)


def main():
    default = tomllib.loads((ROOT / "uavsim" / "default.toml").read_text())
    cases = [("(default)", default)] + [(f.name, tomllib.loads(f.read_text()))
                                         for f in sorted((ROOT / "scenarios").glob("*.toml"))]
    print("| scenario | validator only (dict) | validator + dataclasses | validator + pydantic v2 |")
    print("|---|---:|---:|---:|")
    for name, given in cases:
        a = median_ms(lambda: plain(given, name))
        b = median_ms(lambda: schema.resolve(given, name, registry=REGISTRY))
        c = median_ms(lambda: MODEL.model_validate(plain(given, name)))
        print(f"| {name} | {a:.3f} | {b:.3f} | {c:.3f} |")


if __name__ == "__main__":
    main()
