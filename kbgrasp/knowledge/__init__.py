"""The knowledge base: collection and the SQLite store.

The package itself holds only defaults that the command line shows without loading
the simulator.
"""

DEFAULT_MAX_ATTEMPTS = 10  # grasp attempts per slot before it counts as failed
