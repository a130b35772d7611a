"""``python -m dynfly.aggregate``."""

import sys

from dynfly.aggregate.cli import main

if __name__ == "__main__":
    sys.exit(main())
