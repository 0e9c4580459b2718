"""``python -m robustpi.cli``: the same as the ``robustpi`` command."""

import sys

from .main import main

sys.exit(main())
