"""Golden outputs of whole commands: a change that is not meant to change results must not change a byte.

``tests/golden/outputs.json`` holds the SHA-256 of ``episodes.csv``, ``events.csv`` and
``allocations.csv`` that these commands write: a comparison of all modes, and the
three dynamic scenarios (one through two worker processes). ``test_golden.py``
checks that the primary-region search ``best-throughput`` changes nothing but
the runs that use it.

Regenerate only after a change that is meant to change results:
``python tests/golden/test_golden_outputs.py > tests/golden/outputs.json``.
"""

import hashlib
import json
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

if __name__ == "__main__":  # run as a script to regenerate its file: find tests/conftest.py as pytest does
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from conftest import run_cli

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
GOLDEN_FILE = Path(__file__).parent / "outputs.json"
COMMANDS = {
    "compare": ["compare", SCENARIOS / "default.toml", "--runs", "2", "--episodes", "2", "--steps", "30"],
    "wildfire": ["run", SCENARIOS / "dynamic-wildfire.toml", "--runs", "2", "--episodes", "3", "--steps", "50"],
    "relay": ["run", SCENARIOS / "dynamic-relay-failure.toml", "--runs", "2", "--episodes", "7", "--steps", "300",
              "--jobs", "2", "--batch", "1"],
    "moving": ["run", SCENARIOS / "dynamic-moving-receiver.toml", "--runs", "2", "--episodes", "4"],
}
FILES = ("episodes.csv", "events.csv", "allocations.csv")


def digests(out: Path) -> dict:
    """Run every command into ``out`` and return ``{"name/file": sha256}``."""
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = dict(zip(COMMANDS, pool.map(lambda kv: run_cli(*kv[1], "--quiet", "--out", out / kv[0]),
                                              COMMANDS.items())))
    for name, r in results.items():
        assert r.returncode == 0, (name, r.stderr)
    return {f"{name}/{f}": hashlib.sha256((out / name / f).read_bytes()).hexdigest()
            for name in sorted(COMMANDS) for f in FILES}


def test_outputs_are_byte_for_byte_the_golden_ones(tmp_path):
    golden = json.loads(GOLDEN_FILE.read_text())
    assert len(golden) == len(COMMANDS) * len(FILES)
    assert digests(tmp_path) == golden


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        json.dump(digests(Path(tmp)), sys.stdout, indent=1, sort_keys=True)
        print()
