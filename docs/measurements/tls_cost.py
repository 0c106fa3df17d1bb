"""Units per second of one small sweep on a real 2-worker LocalCluster: TLS with temporary credentials (as uavsim
starts it) against plain tcp, alternated 3 times. Run it under `nice -n 10 python docs/measurements/tls_cost.py`
and read /proc/loadavg and the host reference beside (docs/guide/scenarios.md#trust-model quotes it).
"""
import json
import logging
import tempfile
import time

import dask
from distributed import Client, LocalCluster
from uavsim.paper.bench import host_reference
from uavsim.scenario.options import RunOptions
from uavsim.sweep.cluster import LOOPBACK, NO_HTTP_ROUTES, local_security
from uavsim.sweep.runner import run_sweep
from uavsim.sweep.spec import build

def spec():
    return build(None, ["seed=" + ",".join(str(i) for i in range(1, 121))], None, [0],
                 RunOptions(runs=1, episodes=1, steps=5).overrides(), [])

def once(tls: bool) -> dict:
    t0 = time.perf_counter()
    kw = dict(protocol="tls://", security=local_security()) if tls else dict(protocol="tcp://")
    with dask.config.set(NO_HTTP_ROUTES):
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host=LOOPBACK,
                               dashboard_address=f"{LOOPBACK}:0", scheduler_kwargs={"dashboard": False},
                               silence_logs=logging.CRITICAL, **kw)
    client = Client(cluster, set_as_default=False)
    client.wait_for_workers(2)
    start_s = time.perf_counter() - t0
    try:
        s = spec()
        with tempfile.TemporaryDirectory() as d:
            run_sweep(s, d + "/warm", client=client, batch=1)  # imports and numba caches on the workers
            m = run_sweep(s, d + "/out", client=client, batch=1)
        return {"units": m["units_this_time"], "units_wall_s": m["units_wall_s"], "start_s": round(start_s, 2)}
    finally:
        client.close(); cluster.close()

if __name__ == "__main__":
    print("host reference before:", round(host_reference(), 3), "s", "loadavg:", open("/proc/loadavg").read().strip())
    rows = []
    for trial in range(3):
        print("host reference:", round(host_reference(), 3), "s", flush=True)
        for tls in (True, False):
            r = once(tls)
            r.update(tls=tls, trial=trial, loadavg=open("/proc/loadavg").read().split()[:3])
            r["units_per_s"] = round(r["units"] / r["units_wall_s"], 1)
            print(json.dumps(r), flush=True)
            rows.append(r)
    print("host reference after:", round(host_reference(), 3), "s")
