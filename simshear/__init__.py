"""simshear: 2D discrete element simulation of granular simple shear and its micro-macro analysis.

The Python API (`simshear.api`), for notebooks and scripts:

    import simshear
    cfg = simshear.load_config("configs/tiny.yaml", {"shear.friction": 0.3})
    simshear.run(cfg, "tiny.h5")
    df = simshear.open_run("tiny.h5").series_frame()
    a = simshear.analyze("tiny.h5")
    a.summary.first_peak_stress_ratio, a.figures()

The names are loaded on first use, so that `import simshear` (and the command line) stays fast.
"""

import os as _os

__version__ = "0.1.0"

# numba formats an error message, with colours, for every typing attempt that fails, tens of thousands
# while the core compiles (its operators are tried template by template), and simshear shows none of
# them: without the colouring a cold compile takes 1.9% fewer instructions (callgrind, the serial
# variant). Set before anything imports numba; a user's own setting is kept.
_os.environ.setdefault("NUMBA_DISABLE_ERROR_MESSAGE_HIGHLIGHTING", "1")

__all__ = [
    "Analysis",
    "RunFile",
    "Summary",
    "__version__",
    "analyze",
    "load_config",
    "open_run",
    "resume",
    "run",
]


def __getattr__(name: str):
    if name in __all__:
        from simshear import api

        return getattr(api, name)
    raise AttributeError(f"module 'simshear' has no attribute {name!r}")


def __dir__():
    return sorted({*globals(), *__all__})
