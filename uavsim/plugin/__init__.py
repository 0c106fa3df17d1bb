"""The plugin contract: the types a plugin touches (`protocol`), the typed hooks (`hookspec`), the
parameter declarations (`params`), the registry of what the plugins offer (`registry`) and
discovery (`manager`). It imports only from :mod:`uavsim.physics`."""
