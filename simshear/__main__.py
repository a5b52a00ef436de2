"""`python -m simshear` runs the command line."""

import os
import signal
import sys

if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:  # SIGTERM while importing: 130, not 143
    signal.signal(signal.SIGTERM, lambda signum, frame: (os.write(2, b"interrupted\n"), os._exit(130)))

from simshear.cli import main  # noqa: E402

sys.exit(main())
