"""A plugin module that loads at once in the command's process and blocks for an hour on import in a Dask worker.

The sweep asks every worker for its uavsim and plugins (importing this module there) before any work: that call
must give up within its deadline (``uavsim.call-timeout``) with one line, not wait for ever
(tests/sweep/test_sweep_faults.py). It registers nothing.
"""

import time

from distributed import Worker

if any(True for _ in Worker._instances):  # a worker process: the command's own process holds no Worker
    time.sleep(3600)
