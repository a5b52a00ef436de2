"""`python -m simshear` runs the command line."""

import os
import signal
import sys

if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:  # SIGTERM while importing: 130, not 143
    signal.signal(signal.SIGTERM, lambda signum, frame: (os.write(2, b"interrupted\n"), os._exit(130)))

from simshear.cli import main  # noqa: E402

# the guard matters: worker processes of `sweep -j N` and of Dask's LocalCluster are spawned, and a
# spawned child re-imports the parent's main module (as __mp_main__); unguarded, each worker would run
# the parent's whole command line again instead of its task
if __name__ == "__main__":
    sys.exit(main())
