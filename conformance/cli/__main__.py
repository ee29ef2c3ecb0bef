"""``python -m conformance.cli``: the same as the ``jara-conform`` command."""

import sys

from conformance.cli import main

sys.exit(main())
