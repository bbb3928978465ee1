"""``python -m deploy`` = ``python -m deploy.onboard``."""

import sys

from deploy.onboard import cli

sys.exit(cli())
