"""`python -m simshear` runs the command line."""

import sys

from simshear.cli import main

# the guard matters: worker processes of `sweep -j N` and of Dask's LocalCluster are spawned, and a
# spawned child re-imports the parent's main module (as __mp_main__); unguarded, each worker would run
# the parent's whole command line again instead of its task
if __name__ == "__main__":
    sys.exit(main())
