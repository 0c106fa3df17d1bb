"""The built-in strategies of uavsim, installed as the package ``uavsim_plugins``.

Each module is a plugin registered through the ``uavsim`` entry-point group,
exactly as a third-party plugin would be; the engine names none of them.
"""
