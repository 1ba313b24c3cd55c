"""Collision-axis profiles, densest-particle and sink-mass histories (cloudsph.analysis.profiles)."""

from __future__ import annotations

import numpy as np
import pytest

from cloudsph import units
from cloudsph.analysis.profiles import axis_profile, densest_history, sink_history, snapshot_files
from cloudsph.cli import main
from cloudsph.errors import InputError
from cloudsph.io.snapshot import read_snapshot, write_snapshot
from cloudsph.simulation import snapshot_name
from cloudsph.state import KIND_ICM, GasParticles, SinkParticles


def _gas(n, seed=0):
    rng = np.random.default_rng(seed)
    gas = GasParticles.empty(n)
    gas.position[:] = rng.uniform(-1, 1, size=(n, 3))
    gas.velocity[:] = rng.normal(size=(n, 3))
    gas.mass[:] = rng.uniform(0.5, 1.5, size=n)
    gas.smoothing_length[:] = 0.1
    gas.density[:] = rng.uniform(1, 100, size=n)
    return gas


def test_axis_profile_selects_the_slab_and_adds_ram_pressure(tmp_path):
    gas = _gas(2000)
    gas.kind[:100] = KIND_ICM
    p_th = np.linspace(1.0, 2.0, gas.n)
    snap = read_snapshot(write_snapshot(tmp_path / "s.hdf5", gas, None, 0.1,
                                        extra_gas={"Pressure": p_th}))
    prof = axis_profile(snap, 0.4, centre=(0.1, -0.2))
    inside = ((np.abs(gas.position[:, 1] - 0.1) < 0.2) & (np.abs(gas.position[:, 2] + 0.2) < 0.2)
              & (gas.kind != KIND_ICM))
    assert prof.x.size == inside.sum() > 0
    assert np.all(np.diff(prof.x) >= 0)
    cloud = gas.kind != KIND_ICM
    vframe = np.sum(gas.mass[cloud] * gas.velocity[cloud, 0]) / gas.mass[cloud].sum()
    assert prof.frame_velocity_x == pytest.approx(vframe, rel=1e-13)
    order = np.argsort(gas.position[inside, 0])
    rho = gas.density[inside][order]
    vx = gas.velocity[inside, 0][order]
    assert np.allclose(prof.pressure_ram, rho * (vx - vframe) ** 2, rtol=1e-13)
    assert np.allclose(prof.pressure_total, p_th[inside][order] + rho * (vx - vframe) ** 2, rtol=1e-13)
    assert np.array_equal(prof.velocity_y, gas.velocity[inside, 1][order])
    assert axis_profile(snap, 0.4, (0.1, -0.2), icm=True).x.size == (
        (np.abs(gas.position[:, 1] - 0.1) < 0.2) & (np.abs(gas.position[:, 2] + 0.2) < 0.2)).sum()
    with pytest.raises(InputError, match="--thickness"):
        axis_profile(snap, -1.0)


def _run(tmp_path, with_sinks=True, pressure=True):
    d = tmp_path / "run"
    d.mkdir()
    rho_sink_cgs = 3e-13
    cfg = f"[sinks]\ndensity_g_cm3 = {rho_sink_cgs}\n"
    for i in range(4):
        gas = _gas(120, seed=i)
        gas.density[:] = np.arange(1, 121, dtype=float) * (i + 1)  # rank r holds (121 - r)(i + 1)
        sinks = SinkParticles.empty(0)
        if with_sinks and i >= 1:
            sinks = SinkParticles.empty(1 if i < 3 else 2)
            sinks.ids[:] = [7, 9][: sinks.n]
            sinks.mass[:] = [0.1 * i, 0.05][: sinks.n]
            sinks.formation_time[:] = [0.02, 0.05][: sinks.n]
            sinks.radius[:] = 0.01
        extra = {"Pressure": np.ones(gas.n)} if pressure else None
        write_snapshot(d / snapshot_name(i), gas, sinks, 0.01 * i, cfg, extra_gas=extra)
    return d, rho_sink_cgs


def test_densest_history(tmp_path):
    d, rho_sink_cgs = _run(tmp_path)
    hist = densest_history(snapshot_files(d), (1, 30, 50, 500))
    k = np.arange(1, 5)[:, None]
    assert np.array_equal(hist.density[:, :3], np.array([120.0, 91.0, 71.0])[None, :] * k)
    assert np.all(np.isnan(hist.density[:, 3]))  # only 120 particles
    assert np.allclose(hist.time_myr, 0.01 * np.arange(4) * units.TIME_MYR)
    assert hist.rho_sink == pytest.approx(rho_sink_cgs / units.DENSITY_G_CM3)


def test_sink_history(tmp_path):
    d, _ = _run(tmp_path)
    hist = sink_history(snapshot_files(d))
    assert list(hist.ids) == [7, 9]
    assert np.isnan(hist.mass[0]).all()
    assert np.allclose(hist.mass[1:, 0], [0.1, 0.2, 0.3])
    assert np.isnan(hist.mass[1:3, 1]).all() and hist.mass[3, 1] == 0.05
    assert np.allclose(hist.total, [0.0, 0.1, 0.2, 0.35])
    assert np.allclose(hist.formation_time_myr, np.array([0.02, 0.05]) * units.TIME_MYR)


def test_plot_commands(tmp_path, capsys):
    d, _ = _run(tmp_path, pressure=False)
    out = tmp_path / "figs"
    assert main(["plot", "profiles", str(d), "--thickness", "0.8", "--snapshots", "1,3",
                 "-o", str(out)]) == 0
    cap = capsys.readouterr()
    assert "no Pressure field" in cap.err
    assert sorted(p.name for p in out.iterdir()) == ["profiles_0001.png", "profiles_0003.png"]
    assert main(["plot", "densest", str(d), "--data", str(tmp_path / "d.npz"),
                 "-o", str(tmp_path / "d.png")]) == 0
    dd = np.load(tmp_path / "d.npz")
    assert dd["density_g_cm3"][0, 0] == pytest.approx(120 * units.DENSITY_G_CM3)
    assert main(["plot", "sinks", str(d), "--data", str(tmp_path / "s.npz"),
                 "-o", str(tmp_path / "s.png")]) == 0
    assert (tmp_path / "s.png").stat().st_size > 1000
    assert np.load(tmp_path / "s.npz")["mass_msun"].shape == (4, 2)


def _one_error(capsys, argv, needle):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err


def test_plot_bad_input(tmp_path, capsys):
    d, _ = _run(tmp_path, with_sinks=False)
    _one_error(capsys, ["plot", "sinks", str(d), "-o", str(tmp_path / "s.png")], "no sinks")
    empty = tmp_path / "empty"
    empty.mkdir()
    for what in ("profiles", "densest", "sinks"):
        _one_error(capsys, ["plot", what, str(empty)], "no snapshot")
    _one_error(capsys, ["plot", "profiles", str(d), "--thickness", "0.8", "--centre", "5,5"],
               "no particles")
    _one_error(capsys, ["plot", "profiles", str(d), "--snapshots", "9"], "--snapshots")
    _one_error(capsys, ["plot", "densest", str(d), "--ranks", "0"], "--ranks")


def test_profiles_default_to_the_collision_axis(tmp_path, capsys):
    from cloudsph.analysis.profiles import collision_axis

    d = tmp_path / "run"
    d.mkdir()
    gas = _gas(3000)
    gas.position[:, 1:] += 1.0  # the clouds collide along the line (y, z) = (1, 1), as in model 8
    write_snapshot(d / snapshot_name(0), gas, None, 0.0)
    y, z = collision_axis(snapshot_files(d))
    com = (gas.mass[:, None] * gas.position).sum(axis=0) / gas.mass.sum()
    assert (y, z) == pytest.approx((com[1], com[2]), rel=1e-13) and abs(y - 1.0) < 0.05
    assert main(["plot", "profiles", str(d), "-o", str(tmp_path / "p")]) == 0
    assert f"({y:.4g}, {z:.4g}) pc" in capsys.readouterr().out
    # a periodic box: its centre, wherever the mass is
    periodic = tmp_path / "periodic"
    periodic.mkdir()
    write_snapshot(periodic / snapshot_name(0), gas, None, 0.0, box_size=[4.0, 2.0, 3.0],
                   box_lo=[-1.0, -0.5, -1.0])
    assert collision_axis(snapshot_files(periodic)) == (0.5, 0.5)


def _sinks_csv(path, rows):
    from cloudsph.sinks.history import SINK_HISTORY_COLUMNS

    lines = [",".join(SINK_HISTORY_COLUMNS)]
    for t, sid, m in rows:
        lines.append(",".join([repr(t), str(sid), repr(m)] + ["0.0"] * (len(SINK_HISTORY_COLUMNS) - 3)))
    path.write_text("\n".join(lines) + "\n")


def test_sink_history_from_the_table_starts_at_formation(tmp_path, capsys):
    from cloudsph.analysis.profiles import sink_history_from_table

    d, _ = _run(tmp_path)
    # sink 7 forms at 0.9025 Myr with 0.5 Msun and accretes; sink 9 forms later; at 0.98 Myr a
    # complete (snapshot) record -- sink 7's mass unchanged, written only because it is one --
    # lacks sink 9: merged away after its last row at 0.96 Myr
    _sinks_csv(d / "sinks.csv", [(0.9025, 7, 0.5), (0.91, 7, 0.8), (0.95, 7, 1.2), (0.95, 9, 0.1),
                                 (0.96, 9, 0.3), (0.98, 7, 1.2), (1.0, 7, 2.0)])
    hist = sink_history_from_table(d / "sinks.csv")
    assert list(hist.ids) == [7, 9]
    np.testing.assert_array_equal(hist.time_myr, [0.9025, 0.91, 0.95, 0.96, 0.98, 1.0])
    np.testing.assert_array_equal(hist.mass[:, 0], [0.5, 0.8, 1.2, 1.2, 1.2, 2.0])
    np.testing.assert_array_equal(hist.mass[:, 1], [np.nan, np.nan, 0.1, 0.3, np.nan, np.nan])
    np.testing.assert_allclose(hist.total, [0.5, 0.8, 1.3, 1.5, 1.2, 2.0], rtol=1e-15)
    np.testing.assert_array_equal(hist.formation_time_myr, [0.9025, 0.95])
    np.testing.assert_array_equal(hist.formation_mass_msun, [0.5, 0.1])
    # the command takes the table over the snapshots
    assert main(["plot", "sinks", str(d), "--data", str(tmp_path / "s.npz"),
                 "-o", str(tmp_path / "s.png")]) == 0
    saved = np.load(tmp_path / "s.npz")
    assert saved["formation_time_myr"][0] == 0.9025 and saved["mass_msun"].shape == (6, 2)
    assert "2 sinks, 2 Msun at t = 1 Myr" in capsys.readouterr().out


def test_sink_history_from_the_table_of_a_run_stopped_between_snapshots(tmp_path, capsys):
    """A sink without a row at the table's last time is not gone: a run stopped (SIGTERM) between
    snapshots ends on a sink-step record that lists only the sinks whose mass changed. A sink is
    gone only from a complete record (a snapshot's) that lacks it."""
    from cloudsph.analysis.profiles import sink_history_from_table, snapshot_times_myr

    d = tmp_path / "run"
    d.mkdir()
    gas = _gas(60)
    code_t = [0.5, 1.0, 1.5]  # snapshots 0..2; the run is stopped at code time 1.7
    t_myr = [units.code_to_myr(t) for t in code_t]
    t_stop = units.code_to_myr(1.7)
    for i, t in enumerate(code_t):
        sinks = SinkParticles.empty(3 if i == 1 else 2)
        sinks.ids[:] = [3, 5, 8][: sinks.n] if i < 2 else [3, 5]
        write_snapshot(d / snapshot_name(i), gas, sinks, t)
    assert np.array_equal(snapshot_times_myr(snapshot_files(d)), t_myr)
    rows = [
        (t_myr[0] * 0.9, 3, 1.0),                          # formations
        (t_myr[0] * 0.9, 5, 2.0),
        (t_myr[0], 3, 1.0), (t_myr[0], 5, 2.0),            # snapshot 0: both unchanged
        (t_myr[0] * 1.5, 8, 0.5),                          # sink 8 forms
        (t_myr[1], 3, 1.5), (t_myr[1], 5, 2.5), (t_myr[1], 8, 0.7),  # snapshot 1: all grew
        (t_myr[1] * 1.2, 5, 3.5),                          # sink 8 merges into sink 5 (+0.7 +0.3)
        (t_myr[2], 3, 1.6), (t_myr[2], 5, 3.6),            # snapshot 2: all grew, no sink 8
        (t_stop, 5, 4.0),                                  # stopped here: only sink 5 grew
    ]
    _sinks_csv(d / "sinks.csv", rows)
    hist = sink_history_from_table(d / "sinks.csv")
    assert list(hist.ids) == [3, 5, 8]
    times = sorted({r[0] for r in rows})
    np.testing.assert_array_equal(hist.time_myr, times)
    nan = np.nan
    np.testing.assert_array_equal(hist.mass[:, 0], [1.0, 1.0, 1.0, 1.5, 1.5, 1.6, 1.6])
    np.testing.assert_array_equal(hist.mass[:, 1], [2.0, 2.0, 2.0, 2.5, 3.5, 3.6, 4.0])
    # sink 8: gone from snapshot 2 on (known only from the snapshot times: every sink grew there)
    np.testing.assert_array_equal(hist.mass[:, 2], [nan, nan, 0.5, 0.7, 0.7, nan, nan])
    # 1.6 + 4.0: sink 3 has no row at the last time and is still there
    assert hist.total[-1] == pytest.approx(5.6, rel=1e-15)
    # the table alone (no snapshot times): snapshot 0 is known complete (unchanged rows), the
    # merge is not -- sink 8 keeps its last mass
    alone = sink_history_from_table(d / "sinks.csv", complete_times_myr=())
    np.testing.assert_array_equal(alone.mass[:, :2], hist.mass[:, :2])
    np.testing.assert_array_equal(alone.mass[:, 2], [nan, nan, 0.5, 0.7, 0.7, 0.7, 0.7])
    assert main(["plot", "sinks", str(d), "-o", str(tmp_path / "s.png")]) == 0
    assert f"3 sinks, 5.6 Msun at t = {t_stop:.4g} Myr" in capsys.readouterr().out
