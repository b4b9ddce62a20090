"""Segment lengths and inertials of the simulated person, scaled by body mass
and height (Winter, *Biomechanics and Motor Control of Human Movement*, 4th
ed., 2009).

Masses, CoMs and radii of gyration: Winter Table 4.1 (Dempster 1955);
lengths as fractions of height: Drillis & Contini (1966), Winter Fig. 4.1.
Inertias about the CoM ``m (r_g L)^2`` (only I_yy acts in the plane). The
exo's thigh and shank are fitted to the person's hip-knee and knee-ankle
distances (Section IV). The tables and the modelling choices (HAT CoM, heel
and ball contacts): docs/architecture.md, "Simulation station, ...".
"""

from __future__ import annotations

import dataclasses as dc

# Winter (2009) Table 4.1 (Dempster): (mass fraction, CoM fraction from
# the proximal end, radius of gyration about the CoM / segment length).
DEMPSTER = {
    "thigh": (0.100, 0.433, 0.323),
    "shank": (0.0465, 0.433, 0.302),
    "foot": (0.0145, 0.50, 0.475),
    "hat": (0.678, 0.626, 0.496),
}
# Drillis & Contini (Winter 2009 Fig. 4.1): segment lengths / height.
DRILLIS_CONTINI = {
    "thigh": 0.245,
    "shank": 0.246,
    "ankle_height": 0.039,
    "hat": 0.288,
    "foot_length": 0.152,
}
HEEL_BACK_FRACTION = 0.23   # of foot length, behind the ankle (our choice)
BALL_FORWARD_FRACTION = 0.50  # of foot length, ahead of the ankle (our choice)


def fitted_link_lengths(height: float) -> tuple[float, float]:
    """Exo thigh and shank lengths fitted to a subject of ``height`` [m]:
    the person's hip-knee and knee-ankle distances (Drillis & Contini),
    rounded to the millimetre as one would set the exo's adjusters."""
    return (round(DRILLIS_CONTINI["thigh"] * height, 3),
            round(DRILLIS_CONTINI["shank"] * height, 3))


@dc.dataclass(frozen=True)
class Segment:
    """A planar rigid segment: mass [kg], length [m], CoM distance from the
    proximal joint along the segment [m], inertia about the CoM [kg m^2]."""

    mass: float
    length: float
    com: float
    inertia: float


@dc.dataclass(frozen=True)
class Anthropometry:
    """The person's segments. Thigh/shank lengths are the (exo-fitted)
    subject lengths; the rest scales with height and body mass."""

    body_mass: float
    height: float
    hat: Segment
    thigh: Segment
    shank: Segment
    foot: Segment
    ankle_height: float
    heel_back: float
    ball_forward: float
    toe_forward: float  # toe tip ahead of the ankle [m]
    foot_com_x: float   # foot CoM ahead of the ankle [m]
    foot_com_z: float   # foot CoM relative to the ankle (negative: below) [m]

    @property
    def leg_mass(self) -> float:
        return self.thigh.mass + self.shank.mass + self.foot.mass

    @property
    def total_mass(self) -> float:
        """Modelled mass (Dempster's fractions sum to 0.998 M)."""
        return self.hat.mass + 2.0 * self.leg_mass


def _segment(name: str, body_mass: float, length: float) -> Segment:
    frac_m, frac_com, frac_rg = DEMPSTER[name]
    m = frac_m * body_mass
    return Segment(m, length, frac_com * length, m * (frac_rg * length) ** 2)


def make_anthropometry(body_mass: float, height: float, *,
                       thigh_length: float | None = None,
                       shank_length: float | None = None) -> Anthropometry:
    """Scale the tables to one subject. ``thigh_length``/``shank_length``
    default to the Drillis & Contini fractions of ``height``."""
    fit_t, fit_s = fitted_link_lengths(height)
    lt = fit_t if thigh_length is None else thigh_length
    ls = fit_s if shank_length is None else shank_length
    foot_len = DRILLIS_CONTINI["foot_length"] * height
    ankle_h = DRILLIS_CONTINI["ankle_height"] * height
    heel = HEEL_BACK_FRACTION * foot_len
    ball = BALL_FORWARD_FRACTION * foot_len
    foot = _segment("foot", body_mass, heel + ball)  # heel-to-ball length
    return Anthropometry(
        body_mass=body_mass, height=height,
        hat=_segment("hat", body_mass, DRILLIS_CONTINI["hat"] * height),
        thigh=_segment("thigh", body_mass, lt),
        shank=_segment("shank", body_mass, ls),
        foot=foot, ankle_height=ankle_h, heel_back=heel, ball_forward=ball,
        toe_forward=foot_len - heel,
        foot_com_x=0.5 * ball, foot_com_z=-0.5 * ankle_h)
