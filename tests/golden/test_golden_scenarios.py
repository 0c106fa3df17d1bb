"""Golden outputs of every shipped scenario in every mode.

``golden/scenarios.json`` holds the SHA-256 of ``episodes.csv``, ``events.csv`` and
``allocations.csv`` for each scenario in ``scenarios/`` and each mode 0-4, on a
short schedule (one run, static scenarios two episodes of 20 slots, dynamic ones
long enough that every scheduled event happens). A change that is not meant to
change results must not change a byte.

The digests are those of every x86-64 CPU: the channel takes ``log2`` and
``power`` from ``uavsim.physics.transcendental`` (correctly rounded), not numpy's
CPU-dispatched ones, whose AVX-512 variants (SVML) round some inputs the other
way. ``part1/mode2`` and ``table-10-grid81-regions9/mode2`` (the same case) meet
such inputs (``tests/reproducibility/test_cpu_independence.py``).

Regenerate only after a change that is meant to change results:
``python tests/golden/test_golden_scenarios.py > tests/golden/scenarios.json``.
"""

from __future__ import annotations

import hashlib
import io
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = Path(__file__).parent / "scenarios.json"
SCENARIOS = sorted(p.name for p in (ROOT / "scenarios").glob("*.toml"))
MODES = (0, 1, 2, 3, 4)
STATIC = {"runs": 1, "episodes": 2, "steps": 20}
#: dynamic scenarios: every event time (slot) falls inside the schedule
DYNAMIC = {
    "dynamic-moving-receiver.toml": {"runs": 1, "episodes": 4, "steps": 300},   # move_pr at 1050
    "dynamic-relay-failure.toml": {"runs": 1, "episodes": 8, "steps": 300},     # events at 750, 1650, 2050
    "dynamic-wildfire.toml": {"runs": 1, "episodes": 3, "steps": 100},          # fire every 10, check every 100
}


def digests(scenario: str, mode: int) -> dict:
    import uavsim

    res = uavsim.simulate(str(ROOT / "scenarios" / scenario), mode=mode, **DYNAMIC.get(scenario, STATIC))
    out = {"episodes.csv": hashlib.sha256(res.csv_text().encode()).hexdigest()}
    for table in ("allocations", "events"):
        buf = io.StringIO()
        res.write_table(buf, table)
        out[f"{table}.csv"] = hashlib.sha256(buf.getvalue().encode()).hexdigest()
    return out


def _name(scenario: str, mode: int) -> str:
    return f"{scenario.removesuffix('.toml')}/mode{mode}"


def test_every_scenario_is_in_the_golden():
    assert sorted(json.loads(GOLDEN.read_text())) == sorted(_name(s, m) for s in SCENARIOS for m in MODES)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_mode_of_the_scenario_gives_its_golden_bytes(scenario):
    golden = json.loads(GOLDEN.read_text())
    assert {m: digests(scenario, m) for m in MODES} == {m: golden[_name(scenario, m)] for m in MODES}


if __name__ == "__main__":
    json.dump({_name(s, m): digests(s, m) for s in SCENARIOS for m in MODES}, sys.stdout, indent=1, sort_keys=True)
    print()
