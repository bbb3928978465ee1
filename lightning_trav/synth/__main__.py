"""``python -m lightning_trav.synth`` runs the synth CLI."""

import sys

from lightning_trav.synth.cli import cli

sys.exit(cli())
