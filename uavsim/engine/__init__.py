"""The engine: time (SimPy processes and the batch, `batch`), the slot kernels (`slotkernels`,
`fusion`, `slotrunner`), the lanes' state (`lanestate`, `channelmaps`), the emergency centre
(`emergency_centre`), the dynamic world (`events`), per-episode metrics (`metrics`), safe
interruption (`interrupt`) and stepping from outside (`stepping`)."""

# physics' log2 and power run numba's twin of their numpy arithmetic, the same bits
from uavsim.engine import transcendental_jit  # noqa: F401
