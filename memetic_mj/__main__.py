"""``python -m memetic_mj`` is ``memetic-mj``."""

import sys

from memetic_mj.cli import main

sys.exit(main())
