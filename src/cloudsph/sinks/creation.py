"""Sink creation (thesis §4.2.4, criteria (1)-(4); Bate, Bonnell & Price 1995 §2.2.3).

A gas particle i (the candidate) and its *group* -- every eligible gas particle within R_sink of
it, the candidate included, i.e. the particles the new sink would swallow -- become a sink only if
all of the following hold. Each criterion is a separate function below:

1. :func:`density_check`: rho_i > rho_sink (thesis: "as soon as the density of a particle exceeds
   rho_sink, it is replaced by a sink particle");
2. :func:`neighbour_check`: h_i <= R_sink / 2 (thesis criterion (1): at least N_neib neighbours;
   at rho = rho_sink the N_neib-neighbour kernel support 2 h is exactly R_sink, see params.py);
3. :func:`collapsing_check`: div v_i < 0 and alpha = |E_therm / E_grav| <= 0.5 and
   alpha + beta <= 1 with beta = |E_rot / E_grav| (thesis criterion (2), BBP95 eqs. 4-5);
4. :func:`bound_check`: E_kin + E_therm + E_grav < 0 (thesis criterion (3), BBP95 eq. 6);
5. :func:`acceleration_divergence_check`: div a_i < 0 (thesis criterion (4), BBP95: the group
   is not being tidally torn apart);
6. :func:`potential_minimum_check`: Phi_i is the smallest potential of the group (Federrath et
   al. 2010; stops a sink forming on the flank of a collapsing core);
7. :func:`separation_check`: no existing sink within ``min_separation_h * h_i`` (thesis: 2 h)
   and the candidate not inside the accretion radius of an existing sink -- checked for the
   candidate *and* for the new sink's position, the centre of mass of its group, which lies up
   to R_sink from the candidate: without the second check a sink could be born inside another's
   R_sink (a candidate just outside it whose group reaches in).

Sinks do not merge (as in the thesis, §4.2.4, and Bate, Bonnell & Price 1995): two sinks closer
than R_sink are a tight pair, which the accretion step handles by giving contested gas to the
sink it is most bound to (thesis §4.2.4), and whose mutual gravity is softened inside 2 hsoft.

Group energies (:func:`group_energies`), in the centre-of-mass frame of the group (positions
``x = r - R_cm``, velocities ``u = v - V_cm``):

* ``E_kin = sum 1/2 m |u|^2``;
* ``E_therm = sum 3/2 m P / rho`` -- the thesis's thermal energy ``U = 3/2 int P dV`` (the
  unnumbered equation after eq. 2.38; the "Equation (2.49)" cited in §4.2.4 does not exist). For
  a gamma = 5/3 ideal gas this is sum m u; for isothermal gas it is sum 3/2 m c_s^2 (BBP95);
* ``E_rot = sum 1/2 m |x x u|^2 / |x|^2`` -- the kinetic energy of the motion perpendicular to
  the radius vector about the centre of mass (BBP95), so E_rot <= E_kin;
* ``E_grav = sum_{i<j} G m_i m_j phi(r_ij, h_ij)``, ``h_ij = (h_i + h_j)/2`` -- **choice**: the
  softened potential energy of the group alone (direct sum over the group with the project's M4
  softening kernel, :mod:`cloudsph.gravity.softening`, eq. 3.32, and the gravity module's default
  pair rule), not the potential of the whole cloud: the criteria ask whether the group is bound
  *by itself*.

Since E_rot <= E_kin, the bound criterion 4 implies alpha + beta < 1; the check is kept because
it is what the thesis states (and it reports the reason when both fail).

``div v`` and ``div a`` are the SPH estimates (thesis §3.1; Monaghan 1992)::

    div A_i = (1 / rho_i) sum_j m_j (A_j - A_i) . grad_i W(r_ij, h_i)        (gather, true M4 gradient)

(``div_v`` from the density engine may be passed instead of the estimate).

:func:`form_sinks`: candidates passing 1 and 2 are taken densest first (ties: smaller id); a
candidate passing all checks becomes a sink at the centre of mass of its group with the group's
mass, momentum and internal angular momentum (spin); the whole group is removed at once, and
later candidates are checked against the new sinks too. Mass, momentum, centre of mass and total
angular momentum (gas orbital + sink orbital + spin) are conserved to round-off.

Group search: with at most :data:`DIRECT_SEARCH_CANDIDATES` candidates each group is found by a
direct pass over the gas (:func:`cloudsph.sinks.near.ball_members`, O(N) per candidate, the
arithmetic of the tree's ball search, ``|x_i - x_j|^2 < R_sink^2`` with the minimum image), else
through an octree built over the gas (O(N log N) once). Both give the same set (sorted), so the
result does not depend on the path; late in a run with sinks a few dense particles near the sinks
are candidates at most block steps, and the build cost more than all the physics of such a step.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from cloudsph.boundaries import Box
from cloudsph.errors import InputError
from cloudsph.gravity.softening import potential_kernel
from cloudsph.sinks.accretion import merge_into_sink, relative
from cloudsph.sinks.near import ball_members
from cloudsph.sinks.params import SinkParams
from cloudsph.sph.kernel import kernel_f
from cloudsph.state import GasParticles, SinkParticles
from cloudsph.tree.neighbours import ball_neighbours
from cloudsph.tree.octree import build_octree

#: up to this many candidates the groups are found by direct passes over the gas (module
#: docstring, "Group search"); an octree build costs about as much as 16 such passes at N = 36 000
DIRECT_SEARCH_CANDIDATES = 16

#: names of the checks, in the order they are applied (reasons reported by :func:`form_sinks`)
CHECKS = ("density", "neighbours", "div_v", "alpha", "alpha_beta", "bound", "div_a",
          "potential_minimum", "separation")


# ------------------------------------------------------------------------------------------
# group energies and SPH divergences
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GroupEnergies:
    """Energies of a candidate group in its centre-of-mass frame (code units, see module doc)."""

    e_kin: float
    e_therm: float
    e_rot: float
    e_grav: float

    @property
    def alpha(self) -> float:
        """|E_therm / E_grav|."""
        return abs(self.e_therm / self.e_grav) if self.e_grav != 0.0 else np.inf

    @property
    def beta(self) -> float:
        """|E_rot / E_grav|."""
        return abs(self.e_rot / self.e_grav) if self.e_grav != 0.0 else np.inf

    @property
    def e_total(self) -> float:
        return self.e_kin + self.e_therm + self.e_grav


@njit(cache=True, fastmath=False)
def _pair_potential_energy(pos, m, h):
    """sum_{i<j} m_i m_j phi(r_ij, (h_i + h_j)/2) (eq. 3.32, G = 1), in a fixed order."""
    n = pos.shape[0]
    w = 0.0
    for i in range(n):
        wi = 0.0
        for j in range(i + 1, n):
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            dz = pos[i, 2] - pos[j, 2]
            r = np.sqrt(dx * dx + dy * dy + dz * dz)
            hij = 0.5 * (h[i] + h[j])
            if r >= 2.0 * hij:
                wi -= m[j] / r
            else:
                wi += m[j] * potential_kernel(r, hij)
        w += m[i] * wi
    return w


@njit(cache=True, fastmath=False)
def _pair_potential(pos, m, h):
    """Potential per unit mass of each member due to the others (eq. 3.32, G = 1)."""
    n = pos.shape[0]
    phi = np.zeros(n)
    for i in range(n):
        p = 0.0
        for j in range(n):
            if j == i:
                continue
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            dz = pos[i, 2] - pos[j, 2]
            r = np.sqrt(dx * dx + dy * dy + dz * dz)
            hij = 0.5 * (h[i] + h[j])
            if r >= 2.0 * hij:
                p -= m[j] / r
            else:
                p += m[j] * potential_kernel(r, hij)
        phi[i] = p
    return phi


def group_potential_energy(positions, masses, h, G=1.0) -> float:
    """Softened potential energy of a group, sum_{i<j} G m_i m_j phi(r_ij, h_ij) (eq. 3.32)."""
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    return G * _pair_potential_energy(pos, np.ascontiguousarray(masses, dtype=np.float64),
                                      np.ascontiguousarray(h, dtype=np.float64))


def group_energies(positions, velocities, masses, h, pressure, density, G=1.0) -> GroupEnergies:
    """E_kin, E_therm, E_rot, E_grav of a group (module docstring); positions already unwrapped
    (relative to the candidate under the minimum image)."""
    x = np.asarray(positions, dtype=np.float64)
    v = np.asarray(velocities, dtype=np.float64)
    m = np.asarray(masses, dtype=np.float64)
    mt = m.sum()
    xc = x - (m[:, None] * x).sum(axis=0) / mt
    u = v - (m[:, None] * v).sum(axis=0) / mt
    e_kin = 0.5 * float(np.sum(m * np.einsum("ij,ij->i", u, u)))
    e_therm = 1.5 * float(np.sum(m * np.asarray(pressure, dtype=np.float64)
                                 / np.asarray(density, dtype=np.float64)))
    r2 = np.einsum("ij,ij->i", xc, xc)
    jj = np.cross(xc, u)
    j2 = np.einsum("ij,ij->i", jj, jj)
    nz = r2 > 0
    e_rot = 0.5 * float(np.sum(m[nz] * j2[nz] / r2[nz]))
    e_grav = group_potential_energy(x, m, h, G)
    return GroupEnergies(e_kin, e_therm, e_rot, e_grav)


@njit(cache=True, fastmath=False)
def _divergence(i, pos, m, field_, h_i, rho_i):
    xi = pos[i, 0]
    yi = pos[i, 1]
    zi = pos[i, 2]
    s = 0.0
    for j in range(pos.shape[0]):
        if j == i:
            continue
        dx = xi - pos[j, 0]
        dy = yi - pos[j, 1]
        dz = zi - pos[j, 2]
        r = np.sqrt(dx * dx + dy * dy + dz * dz)
        if r >= 2.0 * h_i:
            continue
        f = kernel_f(r, h_i, False)
        s += m[j] * f * ((field_[j, 0] - field_[i, 0]) * dx + (field_[j, 1] - field_[i, 1]) * dy
                         + (field_[j, 2] - field_[i, 2]) * dz)
    return s / rho_i


def sph_divergence(i, positions, masses, field_, h_i, rho_i) -> float:
    """SPH divergence of a vector field at member ``i`` of a particle set (module docstring).

    ``positions`` must contain all neighbours of i within 2 h_i (a group within R_sink does,
    since h_i <= R_sink / 2).
    """
    return float(_divergence(int(i), np.ascontiguousarray(positions, dtype=np.float64),
                             np.ascontiguousarray(masses, dtype=np.float64),
                             np.ascontiguousarray(field_, dtype=np.float64), float(h_i),
                             float(rho_i)))


# ------------------------------------------------------------------------------------------
# the criteria
# ------------------------------------------------------------------------------------------
def density_check(density, rho_sink):
    """Criterion 1: rho > rho_sink (elementwise)."""
    return np.asarray(density, dtype=np.float64) > float(rho_sink)


def neighbour_check(h, r_sink):
    """Criterion 2 (thesis (1)): h <= R_sink / 2 (elementwise)."""
    return np.asarray(h, dtype=np.float64) <= 0.5 * float(r_sink)


def collapsing_check(div_v, energies: GroupEnergies, alpha_max=0.5, alpha_beta_max=1.0):
    """Criterion 3 (thesis (2)): ``(div_v < 0, alpha <= alpha_max, alpha + beta <= alpha_beta_max)``
    as three booleans (all must hold)."""
    a, b = energies.alpha, energies.beta
    return bool(div_v < 0.0), bool(a <= alpha_max), bool(a + b <= alpha_beta_max)


def bound_check(energies: GroupEnergies) -> bool:
    """Criterion 4 (thesis (3)): E_kin + E_therm + E_grav < 0 in the centre-of-mass frame."""
    return bool(energies.e_total < 0.0)


def acceleration_divergence_check(div_a) -> bool:
    """Criterion 5 (thesis (4)): div a < 0 (the neighbours are not accelerating apart)."""
    return bool(div_a < 0.0)


def potential_minimum_check(potential, i) -> bool:
    """Criterion 6: member ``i`` has the smallest potential of the group (ties allowed)."""
    p = np.asarray(potential, dtype=np.float64)
    return bool(p[i] <= p.min())


def separation_check(position, h, sink_positions, sink_radii, min_separation_h=2.0,
                     period=None) -> bool:
    """Criterion 7: no sink within ``min_separation_h * h`` (thesis: 2 h) of ``position`` and
    ``position`` not inside any sink's accretion radius."""
    sp = np.asarray(sink_positions, dtype=np.float64).reshape(-1, 3)
    if sp.shape[0] == 0:
        return True
    d = np.sqrt(np.sum(relative(sp, position, period) ** 2, axis=1))
    lim = np.maximum(float(min_separation_h) * float(h), np.asarray(sink_radii, dtype=np.float64))
    return bool(np.all(d >= lim))


# ------------------------------------------------------------------------------------------
# form_sinks
# ------------------------------------------------------------------------------------------
@dataclass
class FormationResult:
    """Outcome of :func:`form_sinks`.

    sinks : all sinks (the old ones first, then the new ones in order of formation)
    keep : bool[N], False for gas particles swallowed by new sinks (compact with
        ``gas.subset(keep)`` and the integrator arrays likewise)
    formed : list of (sink id, candidate gas id, number of gas particles in the sink)
    rejected : {candidate gas id: list of failed check names} for candidates passing 1-2
    """

    sinks: SinkParticles
    keep: np.ndarray
    formed: list = field(default_factory=list)
    rejected: dict = field(default_factory=dict)


def evaluate_candidate(i, gas_pos, velocity, mass, h, density, pressure, acceleration, potential,
                       div_v, group, sink_pos, sink_radii, params: SinkParams, period=None,
                       G=1.0, first_failure: bool = False):
    """All creation checks for candidate ``i`` with group ``group`` (indices, i included).

    Returns the list of failed check names (empty: the candidate forms a sink).
    ``first_failure``: stop at the first failed check, the cheap ones first (density,
    neighbours, separation, and the potential minimum when ``potential`` is given), and return
    only its name; the candidate forms a sink exactly when it would with every check reported.
    ``pressure`` may be a callable ``pressure(group) -> P[group]`` (evaluated only when needed).
    """
    failed = []
    if not density_check(density[i], params.density):
        failed.append("density")
    if not neighbour_check(h[i], params.radius):
        failed.append("neighbours")
    if not separation_check(gas_pos[i], h[i], sink_pos, sink_radii, params.min_separation_h,
                            period):
        failed.append("separation")
    if first_failure:
        if failed:
            return failed[:1]
        if (params.potential_minimum and potential is not None
                and not potential_minimum_check(potential[group],
                                                int(np.flatnonzero(group == i)[0]))):
            return ["potential_minimum"]
        rest = evaluate_candidate(i, gas_pos, velocity, mass, h, density, pressure, acceleration,
                                  potential, div_v, group, sink_pos, sink_radii, params, period,
                                  G)
        return rest[:1]
    if callable(pressure):
        pressure_group = np.asarray(pressure(group), dtype=np.float64)
    else:
        pressure_group = pressure[group]
    x = relative(gas_pos[group], gas_pos[i], period)
    k = int(np.flatnonzero(group == i)[0])
    m = mass[group]
    if div_v is None:
        dv = sph_divergence(k, x, m, velocity[group], h[i], density[i])
    else:
        dv = float(div_v[i])
    en = group_energies(x, velocity[group], m, h[group], pressure_group, density[group], G)
    c_div, c_alpha, c_ab = collapsing_check(dv, en, params.alpha_max, params.alpha_beta_max)
    if not c_div:
        failed.append("div_v")
    if not c_alpha:
        failed.append("alpha")
    if not c_ab:
        failed.append("alpha_beta")
    if not bound_check(en):
        failed.append("bound")
    da = sph_divergence(k, x, m, acceleration[group], h[i], density[i])
    if not acceleration_divergence_check(da):
        failed.append("div_a")
    if params.potential_minimum:
        if potential is None:
            phi = _pair_potential(np.ascontiguousarray(x), np.ascontiguousarray(m),
                                  np.ascontiguousarray(h[group]))
        else:
            phi = potential[group]
        if not potential_minimum_check(phi, k):
            failed.append("potential_minimum")
    return failed


def form_sinks(gas: GasParticles, sinks: SinkParticles, params: SinkParams, *, pressure,
               acceleration, potential=None, div_v=None, velocity=None, eligible=None,
               candidates=None, box: Box | None = None, time: float = 0.0,
               G: float = 1.0, first_failure: bool = False) -> FormationResult:
    """Create the sinks that the current gas state allows (module docstring).

    Parameters
    ----------
    gas, sinks : the particles (not modified)
    params : :class:`SinkParams`
    pressure : (N,) gas pressures (for E_therm = 3/2 sum m P / rho), or a callable
        ``pressure(indices) -> P[indices]`` evaluated for the groups that need it
    acceleration : (N, 3) total gas accelerations (hydro + gravity) for div a
    potential : (N,) gravitational potential per unit mass (gas + sinks), for criterion 6; None:
        the group's own softened potential is used instead
    div_v : (N,) div v from the density engine; None: the SPH estimate over the group
    velocity : (N, 3) velocities synchronised to the current time (block steps: predicted);
        None: ``gas.velocity``
    eligible : bool[N], particles that may be candidates or be swallowed (e.g. ``kind ==
        KIND_CLOUD``); None: all
    candidates : bool[N], particles that may be candidates (the integrator passes the active
        ones, whose densities are current); they must also be eligible; None: all eligible
    box : periodic box (minimum-image separations; new sink positions wrapped); None: open
    time : current code time (the new sinks' formation_time)
    first_failure : ``rejected`` lists only the first failed check of each candidate, the
        cheap checks first (:func:`evaluate_candidate`); the sinks formed are the same. The
        integrator uses it: late in a run the rejected candidates near the sinks are many.

    New sink ids are the ids of their candidate gas particles (unique and traceable).
    """
    n = gas.n
    vel = gas.velocity if velocity is None else np.asarray(velocity, dtype=np.float64)
    pres = pressure if callable(pressure) else np.asarray(pressure, dtype=np.float64)
    acc = np.asarray(acceleration, dtype=np.float64)
    for name, a, shape in (("pressure", np.zeros(n) if callable(pres) else pres, (n,)),
                           ("acceleration", acc, (n, 3)), ("velocity", vel, (n, 3))):
        if a.shape != shape:
            raise InputError(f"{name}: got shape {a.shape}; allowed: {shape}")
    pot = None if potential is None else np.asarray(potential, dtype=np.float64)
    elig = np.ones(n, dtype=bool) if eligible is None else np.asarray(eligible, dtype=bool)
    period = None if box is None or not box.any_periodic else box.period_array()
    keep = np.ones(n, dtype=bool)
    out = _copy_sinks(sinks)
    result = FormationResult(sinks=out, keep=keep)
    if candidates is not None:
        elig_cand = elig & np.asarray(candidates, dtype=bool)
    else:
        elig_cand = elig
    cand = np.flatnonzero(elig_cand & density_check(gas.density, params.density)
                          & neighbour_check(gas.smoothing_length, params.radius))
    if cand.size == 0:
        return result
    order = np.lexsort((gas.ids[cand], -gas.density[cand]))
    cand = cand[order]
    direct = cand.size <= DIRECT_SEARCH_CANDIDATES
    tree = None if direct else build_octree(np.ascontiguousarray(gas.position))
    new = []  # (position, velocity, mass, spin, id)
    for i in cand:
        if not keep[i]:
            continue
        if direct:
            nb = ball_members(gas.position, gas.position[i], params.radius,
                              None if box is None else box.period_array())
        else:
            _, nb = ball_neighbours(gas.position, gas.position[i], params.radius, box=box,
                                    tree=tree)
        group = np.sort(nb[elig[nb] & keep[nb]])
        if i not in group:  # pragma: no cover - the candidate is within 0 of itself
            group = np.sort(np.append(group, i))
        sp = np.concatenate([out.position] + [p[0][None, :] for p in new]) if new else out.position
        sr = np.concatenate([out.radius, np.full(len(new), params.radius)])
        failed = evaluate_candidate(i, gas.position, vel, gas.mass, gas.smoothing_length,
                                    gas.density, pres, acc, pot, div_v, group, sp, sr, params,
                                    period, G, first_failure=first_failure)
        if failed:
            result.rejected[int(gas.ids[i])] = failed
            continue
        x = gas.position[i] + relative(gas.position[group], gas.position[i], period)
        pos, v, msum, spin = merge_into_sink(np.zeros(3), np.zeros(3), 0.0, np.zeros(3),
                                             x, vel[group], gas.mass[group], origin=gas.position[i])
        if period is not None:
            pos = _wrap(pos, box)
        if not separation_check(pos, gas.smoothing_length[i], sp, sr, params.min_separation_h,
                                period):
            # the group's centre of mass, where the sink would be born, lies too close to a sink
            result.rejected[int(gas.ids[i])] = ["separation"]
            continue
        new.append((pos, v, msum, spin, int(gas.ids[i])))
        keep[group] = False
        result.formed.append((int(gas.ids[i]), int(gas.ids[i]), int(group.size)))
    if new:
        k = len(new)
        result.sinks = SinkParticles(
            position=np.concatenate([out.position, np.array([p[0] for p in new])]),
            velocity=np.concatenate([out.velocity, np.array([p[1] for p in new])]),
            mass=np.concatenate([out.mass, np.array([p[2] for p in new])]),
            radius=np.concatenate([out.radius, np.full(k, float(params.radius))]),
            spin=np.concatenate([out.spin, np.array([p[3] for p in new])]),
            formation_time=np.concatenate([out.formation_time, np.full(k, float(time))]),
            ids=np.concatenate([out.ids, np.array([p[4] for p in new], dtype=np.int64)]),
        )
    return result


def _copy_sinks(s: SinkParticles) -> SinkParticles:
    return SinkParticles(position=s.position.copy(), velocity=s.velocity.copy(),
                         mass=s.mass.copy(), radius=s.radius.copy(), spin=s.spin.copy(),
                         formation_time=s.formation_time.copy(), ids=s.ids.copy())


def _wrap(pos, box: Box):
    lo, per = box.lo_array(), box.period_array()
    p = pos.copy()
    on = per > 0
    p[on] = lo[on] + np.mod(p[on] - lo[on], per[on])
    return p
