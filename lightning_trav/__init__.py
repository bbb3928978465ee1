"""lightning_trav: learned traversability maps and long-range planning for off-road robots.

Importing the package must not import torch: ``deploy/`` relies on ``lightning_trav.geo``,
``lightning_trav.planning`` and ``lightning_trav.data.channels`` on a robot without PyTorch.
"""

__version__ = "0.1.0"


class InputError(ValueError):
    """Bad user input: the message is one line naming the file and the problem."""
