"""Sinks through the run driver: a Boss-Bodenheimer run that forms a sink, killed after a
checkpoint and resumed, is bitwise identical (snapshots incl. PartType5, diagnostics, sinks.csv)."""

from __future__ import annotations

import shutil

import h5py
import pytest

from cloudsph.cli import main
from cloudsph.io.checkpoint import list_checkpoints, read_checkpoint
from cloudsph.sinks.history import read_sink_history

# 2007 particles, rho_sink lowered to 3e-16 g/cm^3 so that one sink forms at t = 0.0474 Myr
ARGS = ["--n-gas", "2000", "--no-progress", "--t-end-myr", "0.052",
        "--set", "output.snapshot_interval_myr=0.01", "--set", "sinks.density_g_cm3=3e-16",
        "--set", "output.checkpoint_every_steps=40", "--set", "output.keep_checkpoints=100"]


def _arrays(path):
    with h5py.File(path, "r") as f:
        out = {f"0/{k}": f["PartType0"][k][...] for k in ("Coordinates", "Velocities", "Density",
                                                            "SmoothingLength", "Masses")}
        if "PartType5" in f:
            out.update({f"5/{k}": f["PartType5"][k][...] for k in f["PartType5"]})
        return out


#: the sub-cycled sink integrator and the signal-velocity criterion (their state: acc_gas,
#: n_substeps in the checkpoint)
SUBCYCLED = ["--set", "sinks.subcycle=true", "--set", 'timestep.criterion="signal_velocity"']


#: the accretion options of sinks/accretion.py (stateless:
#: they act on the checkpointed positions and velocities only)
SINK_OPTIONS = SUBCYCLED + ["--set", "sinks.inner_fraction=0.5",
                            "--set", 'sinks.bound_potential="point_mass"',
                            "--set", 'sinks.bound_to="group"']


#: the midpoint RK2 on block steps (its midpoint state: phase, acc_mid, dudt_mid in the
#: checkpoint); its steps cannot be cut off the dt_max grid, so the run ends at 0.06 Myr
RK2 = ["--set", 'timestep.integrator="rk2"', "--t-end-myr", "0.06"]


@pytest.mark.parametrize("extra, n_sinks", [([], 1), (SUBCYCLED, 1), (SINK_OPTIONS, 1), (RK2, 2)],
                         ids=["default", "subcycled", "options", "rk2"])
def test_boss_bodenheimer_with_sinks_resumes_bitwise(tmp_path, extra, n_sinks):
    """n_sinks: one by 0.052 Myr; by 0.06 Myr (the RK2 run) the second of the pair has formed."""
    ref = tmp_path / "ref"
    assert main(["run", "boss-bodenheimer", "--out", str(ref), *ARGS, *extra]) == 0
    history = read_sink_history(ref / "sinks.csv")
    assert len(set(history["sink_id"])) == n_sinks and len(history["t_myr"]) > 5
    # resume from the first checkpoint after the sink formed (sinks.csv has rows by then)
    checkpoints = sorted(list_checkpoints(ref))
    after = [p for p in checkpoints if read_checkpoint(p).state.sinks.n > 0]
    assert len(after) >= 2
    early = after[0]
    state = read_checkpoint(early).state
    assert state.counters.sinks_offset > 0
    resumed = tmp_path / "resumed"
    shutil.copytree(ref, resumed)
    for path in list_checkpoints(resumed):
        if path.name > early.name:
            path.unlink()
    snaps = sorted(p.name for p in ref.glob("snapshot_*.hdf5"))
    written = int(state.counters.snapshot_index)
    for name in snaps[written:]:
        (resumed / name).unlink()
    assert main(["resume", str(resumed), "--no-progress"]) == 0
    for name in snaps:
        a, b = _arrays(ref / name), _arrays(resumed / name)
        assert a.keys() == b.keys(), name
        for key in a:
            assert a[key].tobytes() == b[key].tobytes(), (name, key)
    assert "5/Masses" in _arrays(ref / snaps[-1])
    assert (ref / "sinks.csv").read_bytes() == (resumed / "sinks.csv").read_bytes()
    diag_ref = [ln.rsplit(",", 1)[0] for ln in (ref / "diagnostics.csv").read_text().splitlines()]
    diag_res = [ln.rsplit(",", 1)[0] for ln in (resumed / "diagnostics.csv").read_text().splitlines()]
    assert diag_ref == diag_res
