"""``python -m lightning_trav.data.synth`` runs the synth CLI."""

import sys

from lightning_trav.data.synth.cli import cli

sys.exit(cli())
