"""Golden outputs of the runs that never use ``best-throughput``: the primary-region search changes nothing else.

``golden/without_best_throughput.json`` holds SHA-256 digests of ``episodes.csv``,
``allocations.csv`` and ``events.csv`` computed at commit cea76e1, which has no
``best-throughput``. Modes 2 and 3 never ask for the primary region, so their
bytes must be the same. Modes 0, 1 and 4 with ``nearest-receiver`` forced must
give those rows too; only the ``mode`` column differs (the forced strategy is
not the preset, so the label is ``custom``), and it is left out of their
digests. Everything runs with the exploration decay off (the default), which
must not change a byte either.

Regenerating from the current code would compare the code with itself: run
``python tests/golden/test_golden.py > tests/golden/without_best_throughput.json``
only from a checkout of cea76e1.
"""

from __future__ import annotations

import hashlib
import io
import json
import sys
from pathlib import Path

import pytest

GOLDEN = Path(__file__).parent / "without_best_throughput.json"
SMALL = {"runs": 2, "episodes": 3, "steps": 150}
MOVING = {"runs": 2, "episodes": 8, "steps": 150}  # the PR moves at slot 1050 (episode 7)
NEAREST = {"strategies.primary_region": "nearest-receiver"}

#: name -> (scenario, mode, sets, whether the mode column is left out)
CASES = {
    "default-mode2": (None, 2, {}, False),
    "default-mode3": (None, 3, {}, False),
    "grid12-mode2": ({"world": {"grid": 12, "regions": 9}}, 2, {}, False),
    "grid12-mode3": ({"world": {"grid": 12, "regions": 9}}, 3, {}, False),
    "moving-pr-mode3": ("scenarios/dynamic-moving-receiver.toml", 3, {}, False),
    **{f"default-mode{m}-nearest": (None, m, NEAREST, True) for m in (0, 1, 4)},
    "random-nodes-mode0-nearest": ({"world": {"nodes": "random"}}, 0, NEAREST, True),
    "moving-pr-mode0-nearest": ("scenarios/dynamic-moving-receiver.toml", 0, NEAREST, True),
}


def _digest(text: str, drop_mode: bool) -> str:
    if drop_mode:
        text = "".join(line.split(",", 1)[1] + "\n" for line in text.splitlines())
    return hashlib.sha256(text.encode()).hexdigest()


def digests(name: str, root: Path) -> dict:
    import uavsim

    scenario, mode, sets, drop = CASES[name]
    if isinstance(scenario, str):
        scenario = str(root / scenario)
    schedule = MOVING if name.startswith("moving") else SMALL
    res = uavsim.simulate(scenario, mode=mode, sets=dict(sets), **schedule)
    out = {"episodes.csv": _digest(res.csv_text(), drop)}
    for table in ("allocations", "events"):
        buf = io.StringIO()
        res.write_table(buf, table)
        out[f"{table}.csv"] = _digest(buf.getvalue(), drop)
    return out


ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", sorted(CASES))
def test_runs_without_best_throughput_keep_their_bytes(name):
    expected = json.loads(GOLDEN.read_text())[name]
    assert digests(name, ROOT) == expected


if __name__ == "__main__":
    json.dump({name: digests(name, ROOT) for name in sorted(CASES)}, sys.stdout, indent=1, sort_keys=True)
    print()
