"""``python -m flexdesign``: the ``flexdesign`` command."""

import sys

from .cli import main

sys.exit(main())
