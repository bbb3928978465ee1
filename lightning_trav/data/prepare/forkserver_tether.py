"""Preloaded by `prepare`'s fork server only: importing it ties the server's life to the run's.

The fork server is started by the run; with ``PR_SET_PDEATHSIG`` it gets SIGKILL the moment
the run dies (``kill -9`` included), and its workers, which ask for the same signal, follow.
"""

from lightning_trav.data.prepare.workers import arm_parent_death_signal

arm_parent_death_signal()
