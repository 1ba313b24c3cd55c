"""Boss & Bodenheimer (1979) test: the rotating, m = 2 perturbed cloud fragments into a binary.

Fast tests check the initial conditions against the published numbers; the slow test runs the
preset (``cloudsph run boss-bodenheimer``, 20 005 particles) through the driver and asserts two
sinks on opposite sides of the rotation axis.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cloudsph import units
from cloudsph.cli import main
from cloudsph.problems import boss_bodenheimer as bb
from cloudsph.sinks.history import read_sink_history


def test_initial_conditions_match_the_published_cloud():
    """M = 1 Msun exactly; rho_0 = 3.80e-18 g/cm^3 (published 3.82e-18, 0.6 %); Omega = 7.2e-13
    rad/s solid body; m = 2 mass perturbation of amplitude 0.1; beta = E_rot/|E_grav| = 0.16 and
    alpha = E_therm/|E_grav| = 0.26 for the published mean molecular weight mu = 3 (Boss &
    Bodenheimer 1979; uniform-sphere E_grav = 3/5 GM^2/R). With the project's (thesis) m_bar =
    4e-24 g (mu = 2.39), which the preset uses, alpha = 0.325."""
    a0_sq = units.K_B_CGS * 10.0 / units.MEAN_PARTICLE_MASS_G / units.VELOCITY_CM_S**2
    gas = bb.initial_conditions(20000, a0_sq)
    assert gas.n == 20005
    assert abs(gas.mass.sum() - 1.0) < 1e-14
    assert abs(bb.mean_density_g_cm3() / 3.82e-18 - 1.0) < 0.01
    assert abs(bb.free_fall_time_myr() - 0.03416) < 1e-4
    r_cloud = bb.CLOUD_RADIUS_CM / units.LENGTH_CM
    assert np.max(np.linalg.norm(gas.position, axis=1)) < r_cloud
    omega = bb.OMEGA_RAD_S * units.TIME_S
    lz = np.sum(gas.mass * np.cross(gas.position, gas.velocity)[:, 2])
    inertia = np.sum(gas.mass * (gas.position[:, 0] ** 2 + gas.position[:, 1] ** 2))
    assert abs(lz / (omega * inertia) - 1.0) < 1e-12
    phi = np.arctan2(gas.position[:, 1], gas.position[:, 0])
    ratio = gas.mass / gas.mass.mean()
    fit = np.linalg.lstsq(np.c_[np.ones(gas.n), np.cos(2 * phi)], ratio, rcond=None)[0]
    assert abs(fit[1] / fit[0] - 0.1) < 2e-3
    e_grav = 0.6 * 1.0 / r_cloud
    alpha = 1.5 * a0_sq / e_grav  # E_therm = 3/2 M a0^2 with M = 1
    beta = 0.5 * omega**2 * inertia / e_grav
    assert abs(alpha * units.MEAN_PARTICLE_MASS_G / (3.0 * units.M_H_CGS) - 0.26) < 0.01
    assert abs(alpha - 0.325) < 0.001
    assert abs(beta - 0.16) < 0.01


@pytest.mark.slow
def test_boss_bodenheimer_forms_a_binary(tmp_path):
    """The preset at N = 20 005 (documented in docs/numerics/sinks.md) forms a binary and nothing
    else by 0.056 Myr = 1.64 t_ff: exactly two sinks, on opposite sides of the rotation axis,
    more than 2 R_sink apart, masses within 50 % of each other. Preset: Balsara switch, rho_sink =
    1e-13 g/cm^3, R_sink = 82 AU. Measured (docs/numerics/sinks.md): 0.139 + 0.084 Msun, 290 AU
    apart, from 0.0503 Myr; the same set-up at 30 000 and 50 000 particles also gives exactly two
    (not run here); with constant-alpha viscosity one central sink forms instead."""
    out = tmp_path / "bb"
    assert main(["run", "boss-bodenheimer", "--out", str(out), "--no-progress",
                 "--t-end-myr", "0.056", "--set", "output.snapshot_interval_myr=0.008"]) == 0
    hist = read_sink_history(out / "sinks.csv")
    ids = np.unique(hist["sink_id"])
    assert ids.size == 2
    last = [np.flatnonzero(hist["sink_id"] == i)[-1] for i in ids]
    pos = np.array([[hist[c][k] for c in ("x_pc", "y_pc", "z_pc")] for k in last])
    mass = np.array([hist["mass_msun"][k] for k in last])
    assert np.dot(pos[0, :2], pos[1, :2]) < 0
    assert np.linalg.norm(pos[0] - pos[1]) > 2 * 4.0e-4
    assert min(mass) > 0.01 and math.isclose(mass[0], mass[1], rel_tol=0.5)
