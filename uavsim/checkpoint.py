"""Nothing lost: finished runs are kept as they finish, so that ``--resume`` need not redo them.

While ``uavsim run`` or ``compare`` works, ``DIR/manifest.json`` says
``"complete": false`` and lists the finished runs of every mode; each finished
unit (a group of runs simulated together) is kept in ``DIR/.partial/``. An
interrupted command (Ctrl-C, SIGTERM, a crash) therefore leaves complete files
only. ``--resume`` checks that the scenario is the one that was interrupted,
loads the finished runs and simulates the rest; since a run never depends on
the runs computed with it, the outputs are byte for byte those of an
uninterrupted command. When everything is written, ``.partial/`` is removed
and the manifest says ``"complete": true``.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from .output import _signals_held, atomic_write, atomic_write_json
from .scenario import ScenarioError


def _plain(value):
    """numpy scalars as the Python numbers they hold (exactly, for floats)."""
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot keep {type(value).__name__} in a checkpoint")


class Checkpoint:
    """The finished units of one output folder."""

    def __init__(self, out: Path, identity: dict, manifest: dict, resume: bool) -> None:
        self.out = Path(out)
        self.folder = self.out / ".partial"
        self.identity = json.loads(json.dumps(identity))  # as it will read back from JSON
        self.manifest = manifest
        self.finished: list[dict] = []
        self.saved: list[dict] = []
        if resume:
            self._resume()
        elif self.folder.exists():
            shutil.rmtree(self.folder)  # a fresh start: an older interrupted attempt is dropped
        self.folder.mkdir(parents=True, exist_ok=True)
        self.write_manifest(False)

    def _resume(self) -> None:
        path = self.out / "manifest.json"
        if not path.exists():
            raise ScenarioError(str(path), "", "no manifest to resume from (run without --resume first)")
        try:
            old = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise ScenarioError(str(path), "", f"unreadable manifest ({exc})") from None
        if old.get("complete"):
            raise ScenarioError(str(path), "complete", "the run finished already: nothing to resume")
        for key, value in self.identity.items():
            if old.get("identity", {}).get(key) != value:
                raise ScenarioError(str(path), key, "differs from the interrupted run's; "
                                    "resume with the same scenario, options and modes")
        for entry in old.get("finished", []):
            unit = self.folder / entry["file"]
            if unit.exists():
                self.finished.append(entry)

    def done_runs(self) -> dict[str, set[int]]:
        """Runs already finished, by mode label."""
        out: dict[str, set[int]] = {}
        for entry in self.finished:
            out.setdefault(entry["mode"], set()).update(entry["runs"])
        return out

    def load_into(self, results) -> None:
        """Put the finished units' rows into ``results``."""
        for entry in self.finished:
            data = json.loads((self.folder / entry["file"]).read_text())
            timeline = []
            if entry.get("timeline"):
                with np.load(self.folder / entry["timeline"]) as z:
                    timeline = [(int(k[1:]), z[k]) for k in sorted(z.files, key=lambda k: int(k[1:]))]
            results.add_rows(entry["mode"], [tuple(r) for r in data["rows"]],
                             [tuple(r) for r in data["allocations"]], [tuple(r) for r in data["events"]],
                             timeline)

    def save(self, label: str, runs, payload) -> None:
        """Keep a finished unit, then record it in the manifest."""
        rows, allocations, events, timeline = payload
        stem = f"mode-{label}-runs-{min(runs)}-{max(runs)}"
        entry = {"mode": label, "runs": sorted(int(r) for r in runs), "file": stem + ".json"}
        atomic_write(self.folder / entry["file"],
                     lambda f: json.dump({"rows": rows, "allocations": allocations, "events": events}, f,
                                         default=_plain))
        if timeline:
            entry["timeline"] = stem + ".npz"
            path = self.folder / entry["timeline"]
            tmp = path.with_name("." + path.name + ".tmp.npz")
            with _signals_held():
                try:
                    np.savez(tmp, **{f"r{run}": series for run, series in timeline})
                    tmp.replace(path)
                finally:
                    tmp.unlink(missing_ok=True)
        self.finished.append(entry)
        self.write_manifest(False)

    def write_manifest(self, complete: bool, extra: dict | None = None) -> None:
        body = {**self.manifest, **(extra or {}), "identity": self.identity, "complete": complete}
        if not complete:
            body["finished"] = self.finished
        atomic_write_json(self.out / "manifest.json", body)

    def close(self, manifest: dict) -> None:
        """Everything is written: the final manifest, and no partial files."""
        self.write_manifest(True, manifest)
        shutil.rmtree(self.folder, ignore_errors=True)
