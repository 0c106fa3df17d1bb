"""The optional extras that install the training libraries, and the one-line refusal when one is missing.

``pip install "uavsim-spectrum[sb3]"`` (Stable-Baselines3, SuperSuit), ``[torchrl]`` (TorchRL, TensorDict),
``[rllib]`` (RLlib, torch), each with ``[rl]`` (PettingZoo, Gymnasium); ``[train]`` is the three.
"""

from __future__ import annotations

import sys

from uavsim.extras import install_hint, missing_modules

__all__ = ["install_hint", "require"]


def require(program: str, extra: str, *modules: str) -> None:
    """Import ``modules``; if one is missing, print ``PROGRAM: error: needs M (not installed): pip install ...``
    naming the extra that installs it, and exit with status 2 (what a recipe calls before it trains)."""
    missing = missing_modules(modules)
    if missing:
        print(f"{program}: error: needs {', '.join(missing)} (not installed): {install_hint(extra)}", file=sys.stderr)
        raise SystemExit(2)
