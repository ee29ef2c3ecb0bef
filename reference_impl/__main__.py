"""``python -m reference_impl``: the reference arm's ``serve`` program."""

import sys

from reference_impl.server import main

if __name__ == "__main__":
    sys.exit(main())
