"""Seconds and peak RSS of one ``preference`` allocation at k UAVs, from the emergency centre's weights.

    python docs/measurements/preference_scale.py [ALLOCATION_PY] K

ALLOCATION_PY (default: this tree's ``plugins/allocation.py``) lets an older copy be timed in the same
sitting (``git show REV:plugins/allocation.py > old.py``); each K in a fresh process, so that the peak RSS
is this allocation's. The UAVs sit at random cells of a (10 sqrt(k))-cell square, the regions' centres on
a grid in it, Psi_flight 0.5 J per hop; the last number is a hash of the matching (equal across versions
when they agree). docs/performance.md quotes it, with the host reference it prints.
"""
import importlib.util
import resource
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from uavsim import AllocationWeights
from uavsim.paper.bench import host_reference

args = sys.argv[1:]
path = Path(args.pop(0)) if len(args) > 1 else Path(__file__).resolve().parents[2] / "plugins" / "allocation.py"
k = int(args[0])
spec = importlib.util.spec_from_file_location("allocation_under_test", path)
module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)

side = int(np.sqrt(k))
g = np.random.default_rng(1)
grid = np.stack(np.divmod(np.arange(k), side), axis=1) * 10 + 5
weight = AllocationWeights(g.uniform(3000, 5000, k), g.integers(0, side * 10, (k, 2)), grid, 0.5)
sit = SimpleNamespace(energy=weight.energy)
t0 = time.perf_counter()
got = module.preference(sit, np.arange(k), np.arange(k), weight)
seconds = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(f"k={k} {seconds:.3f} s peak {peak:.0f} MB matching {hash(tuple(got)) & 0xFFFFFFFF:08x} "
      f"host reference {host_reference():.3f} s")
