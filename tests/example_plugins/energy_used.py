"""An observer plugin that adds a metric: the column ``energy_used`` of ``episodes.csv``, and a file of its own.

``energy_used`` is what each UAV spent in the episode, ``energy_start - energy_end`` (J).
``energy_used.txt`` holds the total over every row, written atomically after the run.
"""

from uavsim import hookimpl
from uavsim.io.atomic import atomic_write_text


@hookimpl
def uavsim_episode_columns():
    return {"energy_used": lambda record, batch: record.energy_start - record.energy_end}


@hookimpl
def uavsim_write_outputs(out, results, scenario):
    total = sum(results.values("energy_used").tolist())  # in the order of episodes.csv
    atomic_write_text(out / "energy_used.txt", f"{total!r}\n")
    return ["energy_used.txt"]
