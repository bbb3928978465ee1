"""``python -m lightning_trav``: see lightning_trav.main."""

import sys

from lightning_trav.main import main

if __name__ == "__main__":
    sys.exit(main())
