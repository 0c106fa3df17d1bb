"""The columns of ``episodes.csv`` (and of the Parquet dataset), derived from the one declaration of
the per-UAV metrics, :data:`uavsim.plugin.protocol.EPISODE_METRICS`."""

from uavsim.plugin.protocol import EPISODE_METRICS

#: The per-UAV metrics written to ``episodes.csv``, in column order (from :data:`EPISODE_METRICS`).
CSV_METRICS = tuple(m for m in EPISODE_METRICS if m.csv)
#: The columns every ``episodes.csv`` starts with, in this order.
COLUMNS = ("mode", "run", "episode", "uav", "role", *(m.name for m in CSV_METRICS))
