"""Sink-particle parameters (thesis §4.2.4; Bate, Bonnell & Price 1995), code units (pc, Msun, G = 1).

Sink radius (thesis eq. 4.23)
-----------------------------
The thesis chooses R_sink so that the initial sink mass equals the minimum resolvable mass
``M_min = N_neib m_i`` with ``m_i = M_cld / N_SPH``. A sphere of radius R_sink at the sink density
holds ``M_sink = (4 pi / 3) rho_sink R_sink^3``, so ``M_sink = M_min`` gives

    R_sink = (3 N_neib M_cld / (4 pi N_SPH rho_sink))^(1/3)                     (corrected 4.23)

The thesis prints ``R_sink = (N_neib M_cld / (4 N_SPH rho_sink))^(1/3)``: the volume factor 4 pi / 3
(= 4.18879) is written as 4, which makes R_sink larger by (4 pi / 12)^(1/3) = 1.0155 (1.6 %) and
the sink volume by 4.7 %. Both are available (``variant="corrected"`` (default) / ``"thesis"``).

With the corrected radius the kernel support of a particle at exactly rho_sink that has N_neib
neighbours, ``(4 pi / 3) (2 h)^3 rho_sink = N_neib m``, is ``2 h = R_sink``: this is why the thesis
tests "enough neighbours" by h <= R_sink / 2 (criterion (1) of §4.2.4).

Resolution-matched sink density (``sinks.density_g_cm3 = "resolution"``)
--------------------------------------------------------------------------
A sink can form only if the gas it swallows passes alpha = |E_therm / E_grav| <= 0.5 (criterion
(2) of §4.2.4). For a uniform sphere of M_min = N_neib m_i at the isothermal sound speed a0
(the EOS's T0), alpha = (3/2 M a0^2) / (3/5 G M^2 / R) = 5 a0^2 R / (2 G M), so alpha falls
below a target alpha_t only once R <= 2 alpha_t G M_min / (5 a0^2), i.e. above the density

    rho_sink = 3 M_min / (4 pi R^3),  R = 2 alpha_t G M_min / (5 a0^2),  alpha_t = 0.3.

With the thesis's fixed 1e-12 g/cm^3, coarse runs (few, massive particles) overshoot it by orders
of magnitude and their collapsing clumps pass rho_sink long before the creation checks can
succeed, so no sink forms and the time step collapses; fine runs reach it late. This density is
where N_neib particles first make a bound enough sink: 7.7e-17 g/cm^3 for m_i = 0.005 Msun at
10 K (model 8 at 20 000 particles). For a barotropic EOS a^2 = k_B T(rho)/m_bar is taken at each
density (EOS-B, EOS-mod heat up in the cores). :func:`resolution_sink_density`.

Softening
---------
``softening`` is the M4 softening length of a sink in the project's convention (kernel support
2 h, :mod:`cloudsph.gravity.softening`). Default ``R_sink / 2``: the sink potential is exactly
Newtonian outside the accretion radius and softened only inside it, where gas is accreted anyway
(the thesis softens the sink potential instead of using an inner accretion radius, §4.2.4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cloudsph import units
from cloudsph.errors import InputError

#: default sink creation density rho_sink = 1e-12 g/cm^3 (thesis §4.2.4), g/cm^3
RHO_SINK_G_CM3 = 1.0e-12

R_SINK_VARIANTS = ("corrected", "thesis")
#: potentials of the accretion "bound" test (:mod:`cloudsph.sinks.accretion`)
BOUND_POTENTIALS = ("softened", "point_mass")
#: owner of a particle inside the inner radius of several sinks
INNER_OWNERS = ("nearest", "most_bound")
#: what accreted gas must be bound to: the sink, or also a group of sinks closer than R_sink
BOUND_TO = ("sink", "group")
#: alpha = |E_therm / E_grav| of the N_neib-particle sphere at the resolution-matched rho_sink
ALPHA_RESOLUTION = 0.3


def resolution_sink_density(n_neib: float, particle_mass: float, sound_speed_sq,
                            alpha: float = ALPHA_RESOLUTION) -> float:
    """rho_sink [Msun/pc^3]: the lowest density at which a uniform sphere of M = N_neib m_i has
    alpha = 5 a^2 R / (2 G M) <= ``alpha``, R = (3 M / (4 pi rho))^(1/3) (module docstring;
    criterion (2) of §4.2.4).

    ``sound_speed_sq``: a^2 = k_B T / m_bar in code units (G = 1), a number (isothermal: closed
    form) or a function of density (a barotropic EOS: T(rho) rises in the adiabatic cores, so the
    lowest such density is searched on a grid of 400 points per decade from 1e-24 to 1e-6 g/cm^3;
    where no density reaches ``alpha``, the density of the smallest alpha is returned).
    ``particle_mass`` in Msun."""
    for name, v in (("n_neib", n_neib), ("particle_mass", particle_mass), ("alpha", alpha)):
        if not (float(v) > 0.0 and math.isfinite(float(v))):
            raise InputError(f"{name}: got {v}; allowed: a finite number > 0")
    m_min = float(n_neib) * float(particle_mass)
    if not callable(sound_speed_sq):
        a2 = float(sound_speed_sq)
        if not (a2 > 0.0 and math.isfinite(a2)):
            raise InputError(f"sound_speed_sq: got {a2}; allowed: a finite number > 0")
        radius = 2.0 * float(alpha) * m_min / (5.0 * a2)
        return 3.0 * m_min / (4.0 * math.pi * radius**3)
    rho = np.logspace(-24.0, -6.0, 18 * 400 + 1) / units.DENSITY_G_CM3
    a2 = np.asarray(sound_speed_sq(rho), dtype=np.float64)
    ratio = 5.0 * a2 * (3.0 * m_min / (4.0 * math.pi * rho)) ** (1.0 / 3.0) / (2.0 * m_min)
    ok = np.nonzero(ratio <= alpha)[0]
    return float(rho[ok[0]] if ok.size else rho[int(np.argmin(ratio))])


def sink_radius_eq423(n_neib: float, cloud_mass: float, n_sph: float, rho_sink: float,
                      variant: str = "corrected") -> float:
    """R_sink from the minimum resolvable mass (thesis eq. 4.23), code units.

    Parameters
    ----------
    n_neib : number of neighbours N_neib (thesis: 50)
    cloud_mass : M_cld [Msun] and ``n_sph`` the number of SPH particles N_SPH1 it is made of
        (together the particle mass m_i = M_cld / N_SPH)
    rho_sink : sink density [Msun / pc^3]
    variant : ``"corrected"``: (3 N_neib M_cld / (4 pi N_SPH rho_sink))^(1/3);
        ``"thesis"``: (N_neib M_cld / (4 N_SPH rho_sink))^(1/3) as printed.
    """
    for name, v in (("n_neib", n_neib), ("cloud_mass", cloud_mass), ("n_sph", n_sph),
                    ("rho_sink", rho_sink)):
        if not (float(v) > 0.0 and math.isfinite(float(v))):
            raise InputError(f"{name}: got {v}; allowed: a finite number > 0")
    m_min = float(n_neib) * float(cloud_mass) / float(n_sph)
    if variant == "corrected":
        return (3.0 * m_min / (4.0 * math.pi * float(rho_sink))) ** (1.0 / 3.0)
    if variant == "thesis":
        return (m_min / (4.0 * float(rho_sink))) ** (1.0 / 3.0)
    raise InputError(f"radius_variant: got {variant!r}; allowed: {', '.join(R_SINK_VARIANTS)}")


@dataclass(frozen=True)
class SinkParams:
    """Everything the sink modules need besides the particles (code units).

    radius : accretion radius R_sink [pc] (given, or from :func:`sink_radius_eq423` via
        :meth:`from_resolution`)
    density : creation density rho_sink [Msun / pc^3] (default 1e-12 g/cm^3)
    min_separation_h : a new sink may not form within ``min_separation_h * h_candidate`` of an
        existing sink (thesis: 2 h)
    inner_radius : gas inside this distance of a sink is accreted without checks [pc]
        (0: off, the thesis's choice; Bate et al. 1995 suggest R_sink / 10 .. R_sink / 100)
    softening : M4 softening length of sinks [pc] (support 2 h); None -> R_sink / 2
    alpha_max : creation criterion alpha = |E_therm / E_grav| <= alpha_max (0.5)
    alpha_beta_max : creation criterion alpha + beta <= alpha_beta_max (1.0)
    potential_minimum : require the candidate to be at a local potential minimum (True)
    angular_momentum_check : accretion also requires the specific angular momentum about the
        sink to be below that of a circular orbit at R_sink (Bate et al. 1995 §2.2.2; the
        thesis's "velocity less than that required for an orbit of radius R_sink"); off by default
    merge_radius : bound sink pairs closer than this merge [pc] (:mod:`cloudsph.sinks.merging`);
        None or 0: sinks never merge (the thesis, and Phantom's default)
    bound_potential : the potential of the accretion test "bound to the sink":
        ``"softened"`` (default; the M4-softened pair potential the gas moves in) or
        ``"point_mass"`` (-G (M + m) / r, Phantom's test; :mod:`cloudsph.sinks.accretion`)
    inner_owner : which sink takes a particle inside the inner radius of several sinks:
        ``"nearest"`` (default) or ``"most_bound"`` (smallest two-body energy, the BBP95 rule
        for competing sinks)
    bound_to : ``"sink"`` (default: bound to the accreting sink) or ``"group"`` (also gas bound
        to a group of sinks closer than R_sink to each other, given to its most-bound member;
        :mod:`cloudsph.sinks.accretion`)
    subcycle : sink-sink gravity on its own sub-steps inside each block step
        (:mod:`cloudsph.integrate.sink_step`, "Sub-cycling"); False (default): the sink orbit
        criterion is one of the sinks' block-step criteria
    gas_field_update : with sub-cycling, the gas field on the sinks after an accretion is the
        field before it minus the swallowed particles' terms for the sinks that did not move,
        and a fresh sum only for the moved ones (True, default; exact up to round-off,
        :func:`cloudsph.integrate.sink_step._update_gas_field`); False: a fresh sum for all
        sinks (the former arithmetic, kept for bitwise comparisons)
    """

    radius: float
    density: float = RHO_SINK_G_CM3 / units.DENSITY_G_CM3
    min_separation_h: float = 2.0
    inner_radius: float = 0.0
    softening: float | None = None
    alpha_max: float = 0.5
    alpha_beta_max: float = 1.0
    potential_minimum: bool = True
    angular_momentum_check: bool = False
    merge_radius: float | None = None
    subcycle: bool = False
    bound_potential: str = "softened"
    inner_owner: str = "nearest"
    bound_to: str = "sink"
    gas_field_update: bool = True

    def __post_init__(self):
        if self.bound_potential not in BOUND_POTENTIALS:
            raise InputError(f"SinkParams.bound_potential: got {self.bound_potential!r}; allowed: "
                             f"{', '.join(BOUND_POTENTIALS)}")
        if self.bound_to not in BOUND_TO:
            raise InputError(f"SinkParams.bound_to: got {self.bound_to!r}; allowed: "
                             f"{', '.join(BOUND_TO)}")
        if self.inner_owner not in INNER_OWNERS:
            raise InputError(f"SinkParams.inner_owner: got {self.inner_owner!r}; allowed: "
                             f"{', '.join(INNER_OWNERS)}")
        for name in ("radius", "density", "min_separation_h", "alpha_max", "alpha_beta_max"):
            v = float(getattr(self, name))
            if not (v > 0.0 and math.isfinite(v)):
                raise InputError(f"SinkParams.{name}: got {getattr(self, name)}; allowed: finite > 0")
        if not (0.0 <= float(self.inner_radius) <= float(self.radius)):
            raise InputError(f"SinkParams.inner_radius: got {self.inner_radius}; allowed: "
                             f"0 <= inner_radius <= radius ({self.radius})")
        if self.softening is not None and not (float(self.softening) > 0.0
                                                and math.isfinite(float(self.softening))):
            raise InputError(f"SinkParams.softening: got {self.softening}; allowed: finite > 0 or None")
        if self.merge_radius is not None and not (float(self.merge_radius) >= 0.0
                                                  and math.isfinite(float(self.merge_radius))):
            raise InputError(f"SinkParams.merge_radius: got {self.merge_radius}; allowed: finite >= 0 "
                             "or None")

    @property
    def softening_length(self) -> float:
        """M4 softening length h of sinks [pc] (support 2 h); default R_sink / 2."""
        return 0.5 * float(self.radius) if self.softening is None else float(self.softening)

    @property
    def merge_radius_length(self) -> float:
        """Separation below which bound sink pairs merge [pc]; 0 (default): never."""
        return 0.0 if self.merge_radius is None else float(self.merge_radius)

    @property
    def density_g_cm3(self) -> float:
        return float(self.density) * units.DENSITY_G_CM3

    @classmethod
    def from_resolution(cls, n_neib: float, cloud_mass: float, n_sph: float,
                        rho_sink_g_cm3: float = RHO_SINK_G_CM3, variant: str = "corrected",
                        **kwargs) -> SinkParams:
        """Parameters with R_sink from eq. 4.23 (see :func:`sink_radius_eq423`)."""
        rho = float(rho_sink_g_cm3) / units.DENSITY_G_CM3
        r = sink_radius_eq423(n_neib, cloud_mass, n_sph, rho, variant)
        return cls(radius=r, density=rho, **kwargs)

    @classmethod
    def from_config(cls, section, n_neib: float, particle_mass: float,
                    variant: str = "corrected") -> SinkParams:
        """From a :class:`cloudsph.config.SinksSection` (cgs/pc fields) and the resolution.

        ``particle_mass`` is m_i = M_cld / N_SPH [Msun]; it is used only when
        ``section.radius_pc`` is None (eq. 4.23).
        """
        if section.density_g_cm3 == "resolution":
            raise InputError("sinks.density_g_cm3: got 'resolution'; allowed here: a number "
                             "(the resolution-matched value needs the EOS: cloudsph.engine.sink_density)")
        rho = float(section.density_g_cm3) / units.DENSITY_G_CM3
        if section.radius_pc is None:
            r = sink_radius_eq423(n_neib, particle_mass, 1.0, rho, variant)
        else:
            r = float(section.radius_pc)
        return cls(radius=r, density=rho, min_separation_h=float(section.min_separation_h),
                   inner_radius=inner_radius_of(section, r),
                   softening=None if section.softening_pc is None else float(section.softening_pc),
                   merge_radius=merge_radius_of(section.merge_radius_pc, r),
                   subcycle=bool(section.subcycle), **accretion_options(section))


def merge_radius_of(merge_radius_pc, sink_radius: float) -> float | None:
    """The merge radius [pc] of ``sinks.merge_radius_pc``: None (never), a number, or
    ``"sink_radius"`` for R_sink (Phantom's ``r_merge_cond`` set to the accretion radius)."""
    if merge_radius_pc is None:
        return None
    if merge_radius_pc == "sink_radius":
        return float(sink_radius)
    return float(merge_radius_pc)


def inner_radius_of(section, sink_radius: float) -> float:
    """The inner accretion radius [pc] of the [sinks] section: ``inner_radius_pc``, or
    ``inner_fraction`` R_sink (Phantom's f_acc h_acc) when that is set; both at once (a nonzero
    ``inner_radius_pc`` with an ``inner_fraction``) is refused."""
    frac = getattr(section, "inner_fraction", None)
    if frac is None:
        return float(section.inner_radius_pc)
    if float(section.inner_radius_pc) > 0.0:
        raise InputError(f"sinks.inner_fraction: got {frac} together with sinks.inner_radius_pc = "
                         f"{section.inner_radius_pc}; allowed: one of the two")
    return float(frac) * float(sink_radius)


def accretion_options(section) -> dict:
    """SinkParams keywords of the optional accretion keys (None: the defaults)."""
    out = {}
    if getattr(section, "bound_potential", None) is not None:
        out["bound_potential"] = str(section.bound_potential)
    if getattr(section, "bound_to", None) is not None:
        out["bound_to"] = str(section.bound_to)
    if getattr(section, "inner_owner", None) is not None:
        out["inner_owner"] = str(section.inner_owner)
    return out
