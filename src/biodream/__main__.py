"""``python -m biodream``: the ``biodream`` command."""

import sys

from biodream.cli import main

if __name__ == "__main__":
    sys.exit(main())
