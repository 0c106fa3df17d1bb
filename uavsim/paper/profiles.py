"""The three rule sets ``uavsim reproduce`` judges the paper's claims under.

* ``paper text``: the defaults of docs/model.md (the paper's text, completed);
* ``text + ε decay``: the same with ε decaying 0.9 per episode to 0.01 (the paper states a constant ε);
* ``authors' code``: the rules of the authors' published code where they differ from the text and can
  change the curves (docs/model.md#authors-code; ``scenarios/authors-code.toml`` is the same profile as a
  scenario file).

Each is a set of dotted scenario keys for every mode, plus the strategies each mode takes instead of
its preset (``per_mode``): the authors' code searches the primary region nearest PR and assigns the
sensing UAVs greedily wherever the paper's modes use the centre's choices.
"""

from __future__ import annotations

from dataclasses import dataclass, field

TEXT, DECAY, AUTHORS = "paper text", "text + ε decay", "authors' code"


@dataclass(frozen=True)
class Profile:
    name: str
    sets: dict  # dotted scenario keys, every mode
    per_mode: dict = field(default_factory=dict)  # mode -> dotted keys of that mode only
    effect: str = ""


#: The authors' code, for every mode (scenarios/authors-code.toml holds these, and each mode's own choices of
#: AUTHORS_PER_MODE as [mode_strategies.N] tables; docs/model.md#authors-code).
AUTHORS_SETS = {
    "strategies.reward": "best-so-far",
    "learning.tie": "first",
    "energy.depletion": "clamps",
    "radio.fading": "none",
    "radio.path_loss_exponent": 4.0,
    "radio.p_pt_mw": 20.0,
    "radio.p_uav_mw": 40.0,
    "radio.noise_nw": 1e6,
    "radio.sensing_link": "two-hop",
    "radio.p_source_mw": 40.0,
    "radio.p_uav_ec_mw": 20.0,
    "metrics.lifetime": "energy-minimum",
    "metrics.consumption": "per-lifetime",
}
NEAREST = {"strategies.primary_region": "nearest-receiver"}
GREEDY = {"strategies.sensing_allocation": "serial-dictatorship"}
#: Modes 0, 1 and 4 search the primary region (nearest PR in their code); 0, 3 and 4 assign the sensing UAVs
#: with the centre's weights (greedily in their code). Modes 1 and 2 draw those choices at random.
AUTHORS_PER_MODE = {"0": {**NEAREST, **GREEDY}, "1": dict(NEAREST), "2": {}, "3": dict(GREEDY),
                    "4": {**NEAREST, **GREEDY}}

PROFILES = (
    Profile(TEXT, {}, effect="the defaults of docs/model.md: the paper's text."),
    Profile(DECAY, {"learning.epsilon_decay": 0.9, "learning.epsilon_min": 0.01},
            effect="the paper's text with ε = max(0.01, 0.1 · 0.9^e) in episode e."),
    Profile(AUTHORS, AUTHORS_SETS, AUTHORS_PER_MODE,
            effect="the authors' code: best-so-far reward (10, 2, 4, −0.2, −0.5), first-index ties, primary region "
                   "nearest PR, greedy sensing allocation, an empty battery that stops nothing (and a move at 0 J "
                   "that counts as a stay), no fading, |h|² ∝ d⁻⁴ with their powers, their two-hop sensing link, "
                   "their lifetime (from the slot of the lowest energy) and consumption rate (per lifetime)."),
)
