"""``python -m lightning_trav_deploy`` (from the checkout's root, ``python -m deploy``) runs ``onboard``."""

import sys

from lightning_trav_deploy.onboard import cli

if __name__ == "__main__":
    sys.exit(cli())
