"""Scenarios: the schema and its bounds, TOML loading and overrides (`schema`), and the memory and
output budget checked before anything runs (`budget`). A scenario is always resolved against a
registry of the plugins' declarations, handed in by the caller."""
