"""``python -m flock.cli``: the same as the ``flock`` command."""

import sys

from flock.cli import main

sys.exit(main())
