"""Rigid-body mass properties of a beam model (the single source of the mass distribution)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from launcher_cli.physics.beam import PointMasses, Segments

__all__ = ["MassProperties", "mass_properties"]

# 3-point Gauss-Legendre nodes and weights on [-1, 1] (computed once: the trajectory builds
# its mass tables from a few hundred beams)
_GX, _GW = np.polynomial.legendre.leggauss(3)


@dataclass(frozen=True)
class MassProperties:
    mass: float            # [kg]
    cg: float              # [m] station from the nose
    pitch_inertia: float   # [kg m^2] about the CG, transverse axis


def mass_properties(seg: Segments, points: PointMasses) -> MassProperties:
    """Mass, CG station and transverse inertia about the CG, exact for linear m(x).

    Segment rotary inertia per length (if any) and point-mass rotary inertias are included.
    """
    h = seg.x1 - seg.x0
    m0, m1 = seg.m0, seg.m1
    mass_s = 0.5 * (m0 + m1) * h
    # first moment of a linear density on [x0, x1]
    mom1 = h * (m0 * (2 * seg.x0 + seg.x1) + m1 * (seg.x0 + 2 * seg.x1)) / 6.0
    mass = float(mass_s.sum() + points.m.sum())
    if mass <= 0.0:
        raise ValueError("the beam has no mass")
    cg = float((mom1.sum() + (points.m * points.x).sum()) / mass)
    # second moment about cg by 3-point Gauss (exact for cubic integrand)
    gx, gw = _GX, _GW
    s = 0.5 * (gx + 1.0)
    xs = seg.x0[:, None] + h[:, None] * s[None, :]
    ms = m0[:, None] * (1 - s[None, :]) + m1[:, None] * s[None, :]
    i_s = float(np.sum(0.5 * gw[None, :] * h[:, None] * ms * (xs - cg) ** 2))
    if seg.ri0 is not None and seg.ri1 is not None:
        i_s += float(np.sum(0.5 * (seg.ri0 + seg.ri1) * h))
    i_p = float(np.sum(points.m * (points.x - cg) ** 2 + points.inertia))
    return MassProperties(mass, cg, i_s + i_p)
