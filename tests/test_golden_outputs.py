"""Golden outputs: issue 14 changed validation, checkpoints and workers, never a result.

``tests/golden.json`` holds the SHA-256 of ``episodes.csv``, ``events.csv`` and
``allocations.csv`` that these commands wrote before issue 14 (main at cea76e1): a comparison
of all modes, and the three dynamic scenarios (one through two worker processes).
"""

import hashlib
import json
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from conftest import run_cli

SCENARIOS = Path(__file__).parent.parent / "scenarios"
GOLDEN = json.loads((Path(__file__).parent / "golden.json").read_text())
COMMANDS = {
    "compare": ["compare", SCENARIOS / "default.toml", "--runs", "2", "--episodes", "2", "--steps", "30"],
    "wildfire": ["run", SCENARIOS / "dynamic-wildfire.toml", "--runs", "2", "--episodes", "3", "--steps", "50"],
    "relay": ["run", SCENARIOS / "dynamic-relay-failure.toml", "--runs", "2", "--episodes", "7", "--steps", "300",
              "--jobs", "2", "--batch", "1"],
    "moving": ["run", SCENARIOS / "dynamic-moving-receiver.toml", "--runs", "2", "--episodes", "4"],
}


def test_outputs_are_byte_for_byte_those_before_issue_14(tmp_path):
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = dict(zip(COMMANDS, pool.map(lambda kv: run_cli(*kv[1], "--quiet", "--out", tmp_path / kv[0]),
                                              COMMANDS.items())))
    for name, r in results.items():
        assert r.returncode == 0, (name, r.stderr)
    for rel, digest in GOLDEN.items():
        assert hashlib.sha256((tmp_path / rel).read_bytes()).hexdigest() == digest, rel
    assert len(GOLDEN) == 12
