"""``python -m tworotor_client.sweep``: the sweep command on its own."""

import sys

from tworotor_client.sweep.cli import main

# Guarded: Dask's spawned worker processes import the main module again.
if __name__ == "__main__":
    sys.exit(main())
