"""``python -m esd_replay_ray``: the same as the ``esd-replay-ray`` console script."""

import sys

from .cli import main

sys.exit(main())
