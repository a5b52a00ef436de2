"""Post-processing mathematics of simshear: tensors, fabric, stress-fabric-force and stress-dilatancy.

Modules (one concept each):

- ``tensors``        p, q, q/p, sin(phi), major principal directions, non-coaxiality (Eqs 1, 2, 15)
- ``fabric``         contact-normal and contact-force distributions, second-order Fourier fits (Eqs 3-8)
- ``stress_fabric``  stress from contacts (Eq 9) and the stress-fabric-force relations (Eqs 14, 16)
- ``dilatancy``      robust strain-rate ratios, strain paths, critical-state M, stress-dilatancy (Eqs 17-22)
- ``boundary``       the specimen's stress and strain increments from its walls
- ``elastic``        affine isotropic moduli of a disk packing and elastic strain increments (plastic strains)
- ``peaks``          first peak of a noisy curve (smoothed, followed by softening) and its global maximum
- ``initial_state``  the state at gamma = 0 (K0 in the circle and from the walls, q/p, fabric, z, e)
- ``claims``         the paper's findings tested on one run
- ``ensemble``       mean, standard error and claim fractions over realisations; mean curves
- ``figures``        matplotlib figures over plain arrays (Figs 4, 5, 7-13)

Conventions used everywhere (see each module for the derivations):

- stress and strain (rate) are compression-positive; dilation is negative;
- an angle theta is measured counterclockwise from the +y (vertical) axis, so the unit direction at theta
  is ``(-sin theta, cos theta)``; functions take and return radians, result objects also offer degrees;
- principal directions are axial (period pi) and are wrapped to (-pi/2, pi/2].

``figures`` imports matplotlib and is not imported here, so the numerical modules stay light.
"""

from simshear.analysis import (
    boundary,
    claims,
    dilatancy,
    elastic,
    ensemble,
    fabric,
    initial_state,
    peaks,
    stress_fabric,
    tensors,
)

__all__ = [
    "boundary", "claims", "dilatancy", "elastic", "ensemble", "fabric", "initial_state", "peaks",
    "stress_fabric", "tensors",
]  # fmt: skip
