"""What the paper's open choices do to its claims: a section of ``uavsim reproduce``.

The paper leaves some choices open: how the primary region is searched,
whether exploration decays, the reward values ("arbitrary based on the
experiment"), the energy of a move (10 J in the text, 1 J in the authors'
code) and the channel (fading or not). docs/model.md#decisions fixes each of them. This
module runs the Part-1/Part-2 setting again with the alternatives, one at a
time, and evaluates every paper statement that the report's verdicts mark as
disagreeing or partly agreeing under the model's defaults, with the same rule as
the report (:mod:`uavsim.paper.report_parts`). It writes ``sensitivity.csv``
(``claim,setting,value,holds``) and the report's section.

The defaults are not changed by any of this: the table informs the reader.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from uavsim.api import compare, open_session, simulate
from uavsim.paper.bestcell import BestCellObserver
from uavsim.viz.figures import per_episode
from uavsim.io.atomic import atomic_write
from uavsim.io.csvcells import Writer
from uavsim.scenario.schema import deep_update, nest
from uavsim.paper import profiles, verdicts
from uavsim.paper.claims import MODE_CLAIMS

PAPER_CONSUMPTION_ORDER = ("0", "3", "1", "2", "4")  # least to most (Part-2)
MODES = ("0", "1", "2", "3", "4")


@dataclass(frozen=True)
class Setting:
    """One alternative to the model's defaults (docs/model.md): the overrides, and the modes they change."""

    name: str  # sensitivity.csv "setting"
    value: str  # sensitivity.csv "value"
    sets: dict  # dotted scenario keys
    modes: tuple[str, ...] = MODES  # modes the overrides change; the others keep the default runs
    effect: str = ""  # one sentence: what the setting changes in the model
    per_mode: dict | None = None  # mode -> dotted keys for that mode only (a profile's strategies)


SETTINGS = (
    Setting("defaults", "docs/model.md", {}, (), "the defaults of docs/model.md as they stand."),
    Setting("primary_region", "nearest-receiver", {"strategies.primary_region": "nearest-receiver"}, ("0", "1", "4"),
            "modes 0, 1 and 4 take the region nearest PR (the authors' code) instead of the best R_PU; modes 2 "
            "and 3 draw their regions at random and keep their runs."),
    Setting("learning.epsilon_decay", "0.9 per episode down to epsilon_min 0.01",
            {"learning.epsilon_decay": 0.9, "learning.epsilon_min": 0.01},
            effect="ε falls from 0.1 to 0.01 by episode 22, so a settled UAV stops exploring."),
    Setting("learning.beta2", "0.5", {"learning.beta2": 0.5},
            effect="staying earns +0.5 instead of 0, so every cell pays to stay at."),
    Setting("learning.beta2", "-0.5", {"learning.beta2": -0.5},
            effect="staying costs 0.5, so a UAV at its best cell is pushed to move away and back."),
    Setting("energy.move_j", "10 (the paper's Psi)", {"energy.move_j": 10.0},
            effect="a move costs 10 J instead of 1 J: with about 800 moves per episode that is 8 kJ, more than "
                   "a battery holds."),
    Setting("radio.fading", "none", {"radio.fading": "none"},
            effect="the relay's links lose their Exp(1) gains, so its rate map is the same in every episode."),
    Setting("profile", "authors-code", dict(profiles.AUTHORS_SETS), MODES, profiles.PROFILES[2].effect,
            per_mode=profiles.AUTHORS_PER_MODE),
)
#: The setting that is each profile of :mod:`uavsim.paper.profiles` (index into SETTINGS).
SYMBOL = {verdicts.AGREES: "✓", verdicts.EQUIVALENT: "✓", verdicts.NOISE: "≈", verdicts.DISAGREES: "✗",
          verdicts.UNTESTABLE: "∅", verdicts.DRAWN: "✎"}
PROFILE_SETTING = {profiles.TEXT: 0, profiles.DECAY: 2, profiles.AUTHORS: len(SETTINGS) - 1}


@dataclass
class Outcome:
    """Modes 0-4 under one setting: each mode's results and label, and the greedy check of mode 0."""

    setting: Setting
    runs: dict  # mode -> (Results, label)
    best: BestCellObserver
    steps: int

    def col(self, mode: str, name: str) -> np.ndarray:
        res, label = self.runs[mode]
        return res.column(name, label)

    def net(self, mode: str, metric: str) -> np.ndarray:
        res, label = self.runs[mode]
        return per_episode(res, label, metric)

    def best_array(self, name: str) -> np.ndarray:
        return self.best.array(self.runs["0"][1], name)


@dataclass(frozen=True)
class Claim:
    """A statement of the paper and the report's rule for it: ``rule(outcome) -> (holds, measured)``."""

    key: str  # sensitivity.csv "claim"
    ref: str  # where the paper says it
    quote: str  # the start of the quote as report.md gives it
    rule: Callable[[Outcome], tuple[bool, str]]
    why: str  # one sentence: what in the model decides it


# ----------------------------------------------------------------------------- the report's rule

def _judged(key: str):
    """The claim's rule: the single statistical rule of :mod:`uavsim.paper.verdicts` on its tests."""
    def rule(o: Outcome) -> tuple[bool, str]:
        j = verdicts.judge(key, o, o.setting.value)
        return j.verdict in verdicts.HOLDS, f"{j.verdict}: {j.short()}"

    rule.key = key
    return rule


#: Every claim of the claims table (uavsim.paper.claims) that a run can test, with the report's rule.
CLAIMS = tuple(Claim(c.key, c.ref, c.quote, _judged(c.key), c.why) for c in MODE_CLAIMS if not c.untestable)


# ----------------------------------------------------------------------------- running the settings

def _observed(base: dict, overrides: dict):
    sess = open_session(base, overrides, source="<reproduce sensitivity>")
    best = BestCellObserver()
    sess.pm.register(best, name="uavsim.sensitivity.bestcell")
    return sess, best


def run_setting(setting: Setting, base: dict, default: Outcome) -> Outcome:
    """Modes 0-4 under ``setting``; modes it does not change keep the default outcome's runs."""
    def nested(keys: dict) -> dict:
        out: dict = {}
        for key, value in keys.items():
            deep_update(out, nest(key, value))
        return out

    overrides = nested(setting.sets)
    per_mode = setting.per_mode or {}
    runs = {m: default.runs[m] for m in MODES if m not in setting.modes}
    if "strategies" in overrides or per_mode:
        # compare() runs every mode as its preset: a strategy override needs one run per mode.
        best = default.best
        for m in setting.modes:
            sess, obs = _observed(base, {**nested({**setting.sets, **per_mode.get(m, {})}), "mode": int(m)})
            res = simulate(session=sess)
            runs[m] = (res, res.labels[0])
            if m == "0":
                best = obs
    else:
        sess, best = _observed(base, overrides)
        res = compare(session=sess, modes=tuple(int(m) for m in setting.modes), jobs=1)
        runs.update({m: (res, m) for m in setting.modes})
    return Outcome(setting, runs, best, default.steps)


@dataclass
class Sensitivity:
    """Every claim under every setting: ``verdict[claim key][setting index] = (holds, measured)``."""

    claims: list[Claim]
    settings: tuple[Setting, ...]
    verdict: dict = field(default_factory=dict)
    runs: int = 0
    wall_s: dict = field(default_factory=dict)
    outcomes: dict = field(default_factory=dict)  # setting index -> Outcome, for the profiles' verdicts

    def profile(self, name: str) -> Outcome:
        """The outcome of one profile of :mod:`uavsim.paper.profiles` (modes 0-4 under its rules)."""
        return self.outcomes[PROFILE_SETTING[name]]

    def rows(self) -> list[tuple[str, str, str, str, str]]:
        return [(c.key, s.name, s.value, "true" if self.verdict[c.key][i][0] else "false",
                 self.verdict[c.key][i][1].split(":", 1)[0])
                for c in self.claims for i, s in enumerate(self.settings)]

    def judgements(self) -> list:
        """Every (claim, setting) judged by the single rule, for ``sensitivity_verdicts.csv``."""
        out = []
        for i, s in enumerate(self.settings):
            if i in self.outcomes:
                out += [verdicts.judge(c.key, self.outcomes[i], f"{s.name} = {s.value}" if i else "defaults")
                        for c in self.claims]
        return out

    def write_csv(self, path) -> None:
        def write(fh):
            w = Writer(fh)
            w.writerow(("claim", "setting", "value", "holds", "verdict"))
            w.writerows(self.rows())

        atomic_write(path, write)

    def section(self) -> str:
        """The report's section (markdown)."""
        heads = [f"{s.name} = {s.value}" if i else "model defaults" for i, s in enumerate(self.settings)]
        lines = ["## What the paper's open choices do to its claims", "",
                 "Every statement below is one the verdicts above do not mark as holding (agrees, or "
                 "equivalent) under the defaults of docs/model.md (plus the Part-2 ranking of modes 0 and 1, "
                 "which the primary-region search decides). Each column runs the Part-1/Part-2 setting again with "
                 f"one choice changed, {self.runs} runs each, seed 1; a cell says whether the statement holds under "
                 "the report's own single rule (✓ agrees or equivalent, ≈ within noise, ✗ disagrees, ∅ untestable, "
                 "✎ drawn by the authors' plotting script; see the section on the three profiles) and the deciding "
                 "test's mean with its Student-t 95% half-width over the runs. The defaults stay as docs/model.md "
                 "gives them: the table informs, it tunes nothing. All "
                 "cells: [sensitivity.csv](sensitivity.csv) (`claim,setting,value,holds,verdict`); every test's "
                 "per-run values: [sensitivity_verdicts.csv](sensitivity_verdicts.csv).", "",
                 "The settings:", ""]
        lines += [f"- **{h}**: {s.effect}" for h, s in zip(heads, self.settings)]
        lines += ["", "| claim (the paper) | " + " | ".join(heads) + " | why |",
                  "|---|" + "---|" * (len(heads) + 1)]
        for c in self.claims:
            cells = [f"{SYMBOL[text.split(':', 1)[0]]} {text}" for ok, text in self.verdict[c.key]]
            lines.append(f"| `{c.key}` ({c.ref}): “{c.quote} …” | " + " | ".join(cells) + f" | {c.why} |")
        lines += ["", "In one line per statement, the settings under which it holds:", ""]
        for c in self.claims:
            yes = [h for h, (ok, _) in zip(heads, self.verdict[c.key]) if ok]
            lines.append(f"- `{c.key}`: " + ("; ".join(yes) if yes else "none of these settings") + ".")
        timing = ", ".join(f"{k} {v:.1f} s" for k, v in self.wall_s.items())
        lines += ["", f"Wall time of the extra runs: {timing}.", ""]
        return "\n".join(lines)


def run_sensitivity(base: dict, default_results, default_best) -> Sensitivity:
    """Evaluate every claim under the model's defaults (``default_results``, modes 0-4, with its greedy check) and
    run the other settings for those that do not hold there (and ``part2_modes01_top``).

    ``base`` is the Part-1/Part-2 scenario as given to :func:`uavsim.open_session`.
    """
    import time

    steps = default_results.scenario.steps
    default = Outcome(SETTINGS[0], {m: (default_results, m) for m in MODES}, default_best, steps)
    first = {c.key: c.rule(default) for c in CLAIMS}
    claims = [c for c in CLAIMS if not first[c.key][0] or c.key == "part2_modes01_top"]
    sens = Sensitivity(claims, SETTINGS, {c.key: [first[c.key]] for c in claims},
                       runs=default_results.scenario.runs, outcomes={0: default})
    for i, s in enumerate(SETTINGS[1:], 1):
        t0 = time.perf_counter()
        outcome = run_setting(s, base, default)
        sens.outcomes[i] = outcome
        for c in claims:
            sens.verdict[c.key].append(c.rule(outcome))
        sens.wall_s[f"{s.name} = {s.value}"] = time.perf_counter() - t0
    return sens
