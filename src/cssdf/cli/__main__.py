"""``python -m cssdf.cli``: the ``cssdf`` command."""

import sys

from . import main

sys.exit(main())
