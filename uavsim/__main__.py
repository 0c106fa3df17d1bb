"""``python -m uavsim ...``: the same as the ``uavsim`` command."""

import sys

from uavsim.cli import main

sys.exit(main())
