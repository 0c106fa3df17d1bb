"""Observers that record a run as it goes: `trace` (``run --trace``) and `positions` (``run --positions``)."""
