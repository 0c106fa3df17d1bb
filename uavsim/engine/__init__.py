"""The engine: time (SimPy processes and the batch, `batch`), the slot kernels (`slotkernels`,
`fusion`, `slotrunner`), the lanes' state (`lanestate`, `channelmaps`), the emergency centre
(`emergency_centre`), the dynamic world (`events`), per-episode metrics (`metrics`), safe
interruption (`interrupt`) and stepping from outside (`stepping`)."""

import importlib
import importlib.util
import warnings

# physics' log2 and power run numba's twin of their numpy arithmetic, the same bits (issue 21)
from uavsim.engine import transcendental_jit  # noqa: F401


def __getattr__(name: str):
    # `uavsim.engine` was one module until 0.2: its names now live in `uavsim.engine.batch`. Kept for one release.
    if name.startswith("__"):
        raise AttributeError(name)
    if importlib.util.find_spec(f"{__name__}.{name}") is not None:
        # `from uavsim.engine import slotkernels` before that submodule is loaded: the submodule itself,
        # not batch's name for it (importing batch from here would start a cycle through lanestate).
        return importlib.import_module(f"{__name__}.{name}")
    batch = importlib.import_module("uavsim.engine.batch")
    if not hasattr(batch, name):
        raise AttributeError(f"module 'uavsim.engine' has no attribute {name!r}")
    warnings.warn(f"uavsim.engine.{name} moved to uavsim.engine.batch.{name}; the old path goes in the next release",
                  DeprecationWarning, stacklevel=2)
    return getattr(batch, name)
