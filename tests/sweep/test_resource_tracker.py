"""An interrupted sweep ends with its one line: the resource tracker the LocalCluster's processes share does not
warn afterwards of the semaphores the killed workers held (it still frees them)."""

import subprocess
import sys

import pytest

#: A process that leaves a semaphore to the tracker as an interrupted command does (os._exit, nothing unregisters
#: it), with or without the sweep's filter; the tracker then cleans up when the process is gone.
LEAK = """
import multiprocessing, os, sys
if sys.argv[1] == "quiet":
    from uavsim.sweep.cluster import _quiet_resource_tracker
    _quiet_resource_tracker()
lock = multiprocessing.get_context("spawn").Lock()  # starts the tracker, which registers the semaphore
os._exit(0)
"""


@pytest.mark.parametrize("how,warns", [("plain", True), ("quiet", False)])
def test_the_tracker_frees_a_killed_process_semaphores_quietly(how, warns):
    done = subprocess.run([sys.executable, "-c", LEAK, how], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0
    assert ("leaked semaphore" in done.stderr) == warns, done.stderr
