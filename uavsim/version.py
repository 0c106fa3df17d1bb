"""The package version, in its own module so that any module can read it without importing the package.

``pyproject.toml`` reads the version from here. The distribution is ``uavsim-spectrum``
(``uavsim`` on the public index is an unrelated project); the import package, the command and
the plugins' entry-point group are ``uavsim``.
"""

from uavsim.extras import DISTRIBUTION  # noqa: F401 (the name to pip install, defined in uavsim.extras)

#: The version of uavsim (the distribution ``uavsim-spectrum``).
__version__ = "0.1.0"
