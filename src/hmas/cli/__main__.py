"""``python -m hmas.cli``: the same as the ``hmas`` command."""

import sys

from hmas.cli import main

sys.exit(main())
