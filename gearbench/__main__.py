"""``python -m gearbench``."""

import sys

from gearbench.cli import main

sys.exit(main())
