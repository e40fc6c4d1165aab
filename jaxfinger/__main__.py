"""`python -m jaxfinger ...`: the same as the `jaxfinger` command."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
