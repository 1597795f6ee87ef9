"""``python -m hmas``."""

import sys

from hmas.cli import main

sys.exit(main())
