"""Numba kernels of the DEM step (no Python objects inside): neighbour search, contact law, walls,
integration and the step loop. The Python layer in `simshear.engine` checks inputs and calls them.

Status codes returned by the step loop (`Engine.run` turns the bad ones into `NumericalError`):

====  ======================  ===========================================================
code  name                    meaning
====  ======================  ===========================================================
0     OK                      all steps done
1     NONFINITE               a position became NaN or infinite
2     OVERLAP                 an overlap exceeded `overlap_limit` x the smaller radius
3     OUT_OF_BOUNDS           a particle left the bounding box `bbox`
4     SLOT_OVERFLOW           a particle has more neighbours than slots (handled by the Engine)
5     WALL_OVERFLOW           more wall candidates than capacity (handled by the Engine)
6     ENERGY_GROWTH           energy grows without a source (checked by the scenes between chunks)
7     GHOST_GROW              the parallel step's ghost windows outgrew its buffer (handled by the Engine)
8     CELL_TOO_SMALL          a side of the periodic cell holds fewer than 3 neighbour cells (2 r_max + skin)
====  ======================  ===========================================================
"""

from __future__ import annotations

from simshear.errors import EXIT_NUMERICAL, SimshearError

OK = 0
NONFINITE = 1
OVERLAP = 2
OUT_OF_BOUNDS = 3
SLOT_OVERFLOW = 4
WALL_OVERFLOW = 5
ENERGY_GROWTH = 6
GHOST_GROW = 7
CELL_TOO_SMALL = 8

STATUS_NAMES = {
    OK: "ok",
    NONFINITE: "non-finite values",
    OVERLAP: "excessive overlap",
    OUT_OF_BOUNDS: "particle outside the bounding box",
    SLOT_OVERFLOW: "neighbour-slot overflow",
    WALL_OVERFLOW: "wall-candidate overflow",
    ENERGY_GROWTH: "energy growing without a source",
    GHOST_GROW: "ghost-window growth",
    CELL_TOO_SMALL: "periodic cell too small",
}

_ADVICE = {
    NONFINITE: "the integration blew up; reduce the timestep factor (dt_factor) or check stiffness and masses",
    OVERLAP: "contacts are too soft for the load or the timestep is too large; reduce the timestep factor, "
    "raise kn, or raise overlap_limit if the overlap is intended",
    ENERGY_GROWTH: "the integration is creating energy; reduce the timestep factor (numerics.timestep_factor)",
    OUT_OF_BOUNDS: "a particle escaped; check the walls (gaps, servo speed vmax) or enlarge bbox",
    CELL_TOO_SMALL: "every side of the periodic cell must be at least 3 x (2 r_max + skin) long (the minimum "
    "image is then unique); use more particles or a less elongated cell",
}


class NumericalError(SimshearError, RuntimeError):
    """The step loop stopped on a numerical failure.

    `cause` is the status code (see module docstring), `step` the step counter at which it was seen.
    """

    exit_code = EXIT_NUMERICAL

    def __init__(self, cause: int, step: int, detail: str = ""):
        self.cause = int(cause)
        self.step = int(step)
        name = STATUS_NAMES.get(self.cause, f"status {self.cause}")
        msg = f"{name} at step {self.step}: {_ADVICE.get(self.cause, '')}"
        if detail:
            msg += f" ({detail})"
        super().__init__(msg)
