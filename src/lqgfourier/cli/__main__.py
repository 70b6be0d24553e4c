"""``python -m lqgfourier.cli``: the command line."""

import sys

from .app import main

if __name__ == "__main__":
    sys.exit(main())
