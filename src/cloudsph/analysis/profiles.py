"""Profiles along the collision axis and time histories read from snapshots (thesis §5.3, §5.4).

* :func:`axis_profile` -- Figs. 5.11-5.13: density, total pressure (thermal + ram), v_x and v_y of
  the particles in a square slab of chosen thickness around the collision axis (x, thesis §5.3:
  "x being the axis of collision"), plotted against x. Ram pressure is rho (v_x - V_x)^2 with V_x
  the mass-weighted mean x-velocity of the cloud gas (the collision's centre-of-mass frame; for a
  symmetric head-on collision V_x = 0). Thermal pressure comes from the snapshot's ``Pressure``
  field, which runs with an equation of state write; without it only the ram part is known and
  :attr:`AxisProfile.has_thermal` is False.
* :func:`densest_history` -- Fig. 5.26: the densities of the densest, 30th and 50th densest
  particles against time.
* :func:`sink_history_from_table` -- Fig. 5.27: every sink's mass against time from the run's
  ``sinks.csv`` (a row at formation, after every accretion step and at every snapshot), so the
  curve starts at the formation time and mass, and a sink is gone only where a complete record
  (a snapshot's) lacks it; :func:`sink_history` reads the snapshots'
  PartType5 instead (runs without the table).
* :func:`collision_axis` -- the (y, z) of the collision axis of a run, the default centre of the
  profiles.

Everything in code units (pc, Msun, G = 1) except where a name says otherwise.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cloudsph.errors import InputError
from cloudsph.state import KIND_CLOUD, KIND_ICM

_SNAP_RE = re.compile(r"^snapshot_(\d+)\.hdf5$")


def snapshot_files(run_dir) -> list[Path]:
    """The ``snapshot_NNNN.hdf5`` files of a run directory in index order (InputError if none)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise InputError(f"RUNDIR: got {run_dir}; allowed: a run directory holding snapshot_NNNN.hdf5")
    files = [p for p in run_dir.iterdir() if _SNAP_RE.match(p.name)]
    if not files:
        raise InputError(f"RUNDIR {run_dir}: holds no snapshot_NNNN.hdf5 files")
    return sorted(files, key=lambda p: int(_SNAP_RE.match(p.name).group(1)))


def collision_axis(files) -> tuple[float, float]:
    """(y, z) in pc of the collision axis of a run, from its first snapshot.

    The collision set-up moves the clouds along x on either side of a line parallel to x
    through the middle of the box (the impact parameter splits them symmetrically in y): for a
    periodic box that is the box centre; for an open box, whose snapshots store no box, it is the
    centre of mass in y and z, which the set-up puts on that line and momentum conservation
    keeps there.
    """
    from cloudsph.io.snapshot import read_snapshot

    snap = read_snapshot(files[0])
    if np.all(snap.box_size > 0):
        centre = snap.box_lo + 0.5 * snap.box_size
        return float(centre[1]), float(centre[2])
    gas = snap.gas
    sel = gas.kind != KIND_ICM if np.any(gas.kind != KIND_ICM) else np.ones(gas.n, bool)
    mass = np.concatenate([gas.mass[sel], snap.sinks.mass])
    pos = np.concatenate([gas.position[sel], snap.sinks.position])
    if mass.sum() <= 0:
        return 0.0, 0.0
    com = (mass[:, None] * pos).sum(axis=0) / mass.sum()
    return float(com[1]), float(com[2])


@dataclass
class AxisProfile:
    """Particles of one snapshot in the slab |y - y0|, |z - z0| < thickness / 2 (code units)."""

    x: np.ndarray
    density: np.ndarray
    pressure_thermal: np.ndarray | None
    pressure_ram: np.ndarray
    velocity_x: np.ndarray
    velocity_y: np.ndarray
    time_myr: float
    thickness: float
    centre: tuple
    frame_velocity_x: float

    @property
    def has_thermal(self) -> bool:
        return self.pressure_thermal is not None

    @property
    def pressure_total(self) -> np.ndarray:
        """Thermal + ram pressure (Fig. 5.11); ram only when the snapshot has no Pressure."""
        if self.pressure_thermal is None:
            return self.pressure_ram
        return self.pressure_thermal + self.pressure_ram


def axis_profile(snap, thickness: float, centre=(0.0, 0.0), icm: bool = False) -> AxisProfile:
    """Density, thermal + ram pressure and velocities of the particles near the collision axis.

    ``thickness`` (pc): side of the square cross-section of the slab around the line
    (y, z) = ``centre``. ICM particles are left out unless ``icm``.
    """
    if not (math.isfinite(thickness) and thickness > 0):
        raise InputError(f"--thickness: got {thickness:g}; allowed: a number > 0 (pc)")
    gas = snap.gas
    cloud = gas.kind != KIND_ICM
    sel = np.ones(gas.n, bool) if icm else cloud.copy()
    y0, z0 = (float(c) for c in centre)
    sel &= np.abs(gas.position[:, 1] - y0) < 0.5 * thickness
    sel &= np.abs(gas.position[:, 2] - z0) < 0.5 * thickness
    mref = gas.mass[cloud] if cloud.any() else gas.mass
    vref = gas.velocity[cloud, 0] if cloud.any() else gas.velocity[:, 0]
    vx_frame = float(np.sum(mref * vref) / np.sum(mref)) if mref.sum() > 0 else 0.0
    order = np.argsort(gas.position[sel, 0], kind="stable")
    idx = np.flatnonzero(sel)[order]
    rho = gas.density[idx]
    vx = gas.velocity[idx, 0]
    p_th = None
    if "Pressure" in snap.extra:
        p_th = np.asarray(snap.extra["Pressure"], dtype=np.float64)[idx]
    return AxisProfile(
        x=gas.position[idx, 0], density=rho, pressure_thermal=p_th,
        pressure_ram=rho * (vx - vx_frame) ** 2, velocity_x=vx, velocity_y=gas.velocity[idx, 1],
        time_myr=float(snap.time_myr), thickness=float(thickness), centre=(y0, z0),
        frame_velocity_x=vx_frame,
    )


@dataclass
class DensestHistory:
    """Densities (code units) of the particles of given density rank, one row per snapshot."""

    time_myr: np.ndarray
    ranks: tuple
    density: np.ndarray  # (n_snapshots, n_ranks); NaN where a snapshot has fewer particles
    rho_sink: float | None  # sink creation density [code units] from the run's config, if known


def _rho_sink(snap):
    """rho_sink [code units] of the run a snapshot belongs to: the configured number, or for
    ``"resolution"`` the value the run derived from its cloud particle mass (engine.sink_density)."""
    try:
        cfg = tomllib.loads(snap.config_toml or "")
    except tomllib.TOMLDecodeError:
        return None
    sinks = cfg.get("sinks", {})
    val = sinks.get("density_g_cm3") if isinstance(sinks, dict) else None
    if isinstance(val, (int, float)) and val > 0:
        from cloudsph import units

        return float(val) / units.DENSITY_G_CM3
    cloud = snap.gas.kind == KIND_CLOUD
    if val == "resolution" and cloud.any():
        from cloudsph import engine
        from cloudsph.config import config_from_toml

        try:
            config = config_from_toml(snap.config_toml, "snapshot config")
        except InputError:
            return None
        return engine.sink_density(config, float(np.mean(snap.gas.mass[cloud])))
    return None


def densest_history(files, ranks=(1, 30, 50), icm: bool = False) -> DensestHistory:
    """Fig. 5.26: density of the ``ranks``-th densest gas particles in each snapshot."""
    from cloudsph.io.snapshot import read_snapshot

    ranks = tuple(int(r) for r in ranks)
    if not ranks or min(ranks) < 1:
        raise InputError(f"--ranks: got {ranks}; allowed: integers >= 1")
    times, rows, rho_sink = [], [], None
    for f in files:
        snap = read_snapshot(f)
        rho = snap.gas.density if icm else snap.gas.density[snap.gas.kind != KIND_ICM]
        srt = np.sort(rho)[::-1]
        rows.append([srt[r - 1] if r <= srt.size else np.nan for r in ranks])
        times.append(snap.time_myr)
        rho_sink = _rho_sink(snap) if rho_sink is None else rho_sink
    return DensestHistory(np.asarray(times), ranks, np.asarray(rows, dtype=np.float64), rho_sink)


@dataclass
class SinkHistory:
    """Sink masses (Msun) per snapshot: ``mass[i, k]`` of sink ``ids[k]`` at ``time_myr[i]``
    (NaN before it forms or after it is gone, e.g. merged)."""

    time_myr: np.ndarray
    ids: np.ndarray
    mass: np.ndarray
    formation_time_myr: np.ndarray
    formation_mass_msun: np.ndarray

    @property
    def total(self) -> np.ndarray:
        return np.nansum(self.mass, axis=1)


def sink_history(files) -> SinkHistory:
    """Fig. 5.27: mass of every sink against time, read from the snapshots' PartType5."""
    from cloudsph import units
    from cloudsph.io.snapshot import read_snapshot

    times, per = [], []
    formed = {}
    for f in files:
        snap = read_snapshot(f)
        times.append(snap.time_myr)
        s = snap.sinks
        per.append(dict(zip(s.ids.tolist(), s.mass.tolist(), strict=True)))
        for i, t in zip(s.ids.tolist(), s.formation_time.tolist(), strict=True):
            formed.setdefault(i, units.code_to_myr(t))
    if not formed:
        raise InputError(
            f"sinks: none of the {len(times)} snapshots holds sink particles (PartType5); "
            "this run formed no sinks"
        )
    ids = np.array(sorted(formed), dtype=np.int64)
    mass = np.full((len(times), ids.size), np.nan)
    col = {int(i): k for k, i in enumerate(ids)}
    for row, d in enumerate(per):
        for i, m in d.items():
            mass[row, col[int(i)]] = m
    first_mass = np.array([mass[np.flatnonzero(np.isfinite(mass[:, k]))[0], k] for k in range(ids.size)])
    return SinkHistory(np.asarray(times), ids, mass, np.array([formed[int(i)] for i in ids]),
                       first_mass)


def snapshot_times_myr(files) -> np.ndarray:
    """The times [Myr] of snapshot files, from their headers only (no particle data read)."""
    from cloudsph import units
    from cloudsph.io.snapshot import open_cloudsph_file

    times = []
    for f in files:
        with open_cloudsph_file(f, "snapshot") as h5:
            try:
                times.append(units.code_to_myr(float(h5["Header"].attrs["Time"])))
            except (KeyError, OSError) as exc:
                raise InputError(f"snapshot {f}: Header/Time unreadable: {exc}") from None
    return np.asarray(times, dtype=np.float64)


def sink_history_from_table(path, complete_times_myr=None) -> SinkHistory:
    """Fig. 5.27 from ``sinks.csv``: each sink's mass from its formation row on.

    What the table records (:mod:`cloudsph.sinks.history`, written by
    :mod:`cloudsph.driver.sinklog`): a row when a sink forms, a row whenever its mass has changed
    since its last row (the records after sink steps, which list only the sinks that changed), and
    at every snapshot a row for every sink present (a *complete* record). Between rows a mass is
    constant and is carried forward. A sink merged away (:mod:`cloudsph.sinks.merging`, the only
    way a sink disappears) gets no further rows, so the table says a sink is gone only through a
    complete record later than its last row that lacks it; from that record on its mass is NaN.
    A sink merely without a row at some time -- in particular at the table's last time when a run
    was stopped between snapshots (SIGTERM, a killed run) -- keeps its last mass.

    Complete record times: the ``complete_times_myr`` at which the table has rows -- by default
    (None) the times of the ``snapshot_NNNN.hdf5`` files in the table's directory (the run
    directory; none there: none) -- and every time at which some sink has a row with the same mass
    as its previous row (only a complete record writes a sink whose mass did not change).
    """
    from cloudsph.sinks.history import read_sink_history

    path = Path(path)
    try:
        table = read_sink_history(path)
    except (OSError, ValueError) as exc:
        raise InputError(f"sink history {path}: unreadable ({exc}); allowed: the sinks.csv a run "
                         "writes") from None
    if table["t_myr"].size == 0:
        raise InputError(f"sink history {path}: no rows; this run formed no sinks")
    if complete_times_myr is None:
        snaps = [p for p in path.parent.iterdir() if _SNAP_RE.match(p.name)]
        complete_times_myr = snapshot_times_myr(snaps)
    times = np.unique(table["t_myr"])
    ids = np.unique(table["sink_id"])
    per_sink = []
    complete = [t for t in np.asarray(complete_times_myr, dtype=np.float64).ravel()
                if np.any(times == t)]
    for sid in ids:
        rows = table["sink_id"] == sid
        t, m = table["t_myr"][rows], table["mass_msun"][rows]
        order = np.argsort(t, kind="stable")
        t, m = t[order], m[order]
        per_sink.append((t, m))
        complete.extend(t[1:][m[1:] == m[:-1]].tolist())
    complete = np.unique(np.asarray(complete, dtype=np.float64))
    mass = np.full((times.size, ids.size), np.nan)
    formed_t, formed_m = np.empty(ids.size), np.empty(ids.size)
    for k, (t, m) in enumerate(per_sink):
        formed_t[k], formed_m[k] = t[0], m[0]
        later = complete[complete > t[-1]]  # complete records after its last row: it is not in them
        gone = later[0] if later.size else np.inf
        alive = (times >= t[0]) & (times < gone)
        last_row = np.searchsorted(t, times[alive], side="right") - 1
        mass[alive, k] = m[last_row]
    return SinkHistory(times, ids, mass, formed_t, formed_m)
