"""``cloudsph branch``: a run continued from a checkpoint under changed settings.

A branch that changes no physics continues the source run bit for bit (the branch machinery
itself does not touch the state); a branch that changes the time-step criterion keeps the source's
history up to the checkpoint, differs after it, and resumes bitwise from its own checkpoints; keys
of the set-up or of the state's layout are refused before anything is written.
"""

from __future__ import annotations

import shutil

import h5py
import pytest

from cloudsph.cli import main
from cloudsph.io.checkpoint import list_checkpoints, read_checkpoint
from restart_cases import assert_same_gas, cut_back_to

# Boss-Bodenheimer at 2 000 particles: self-gravity, block steps, ~60 steps to 0.02 Myr
ARGS = ["--n-gas", "2000", "--no-progress", "--set", "output.snapshot_interval_myr=0.004",
        "--set", "output.checkpoint_every_steps=10", "--set", "output.keep_checkpoints=100"]
T_END = "0.02"


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run to T_END, and a copy of it cut back to a checkpoint near its middle."""
    root = tmp_path_factory.mktemp("branch")
    ref = root / "ref"
    assert main(["run", "boss-bodenheimer", "--out", str(ref), "--t-end-myr", T_END, *ARGS]) == 0
    snaps = sorted(p.name for p in ref.glob("snapshot_*.hdf5"))
    checkpoints = sorted(list_checkpoints(ref))
    middle = checkpoints[len(checkpoints) // 2]
    source = root / "source"
    shutil.copytree(ref, source)
    written = cut_back_to(source, source / "checkpoints" / middle.name, snaps)
    assert 1 < written < len(snaps)
    return ref, source, snaps, written


def _diagnostics_without_wall(path):
    return [line.rsplit(",", 1)[0] for line in path.read_text().splitlines()]


def _tree_bytes(run_dir):
    return {p.relative_to(run_dir): p.read_bytes() for p in sorted(run_dir.rglob("*")) if p.is_file()}


def test_a_branch_that_changes_no_physics_continues_bitwise(reference, tmp_path):
    ref, source, snaps, written = reference
    before = _tree_bytes(source)
    out = tmp_path / "same"
    assert main(["branch", str(source), "--out", str(out), "--set", "output.checkpoint_every_steps=7",
                 "--no-progress"]) == 0
    assert _tree_bytes(source) == before  # the source run is only read
    assert sorted(p.name for p in out.glob("snapshot_*.hdf5")) == snaps
    assert_same_gas(ref, out, snaps)
    assert _diagnostics_without_wall(out / "diagnostics.csv") == _diagnostics_without_wall(ref / "diagnostics.csv")
    log = (out / "run.log").read_text()
    assert "branched from" in log and "branch: output.checkpoint_every_steps = 7 (the source run: 10)" in log


def test_a_branch_with_another_criterion_keeps_the_history_and_resumes_bitwise(reference, tmp_path):
    ref, source, snaps, written = reference
    out = tmp_path / "signal"
    assert main(["branch", str(source), "--out", str(out), "--set", 'timestep.criterion="signal_velocity"',
                 "--no-progress"]) == 0
    assert 'criterion = "signal_velocity"' in (out / "config.toml").read_text()
    assert "criterion" not in (source / "config.toml").read_text()
    assert "branch: timestep.criterion = 'signal_velocity' (the source run: None)" in (out / "run.log").read_text()
    # the history before the branch point is the source's, rows and snapshots
    assert_same_gas(ref, out, snaps[:written])
    n_rows = read_checkpoint(sorted(list_checkpoints(source))[-1]).state.counters.step + 2  # header + step 0
    assert _diagnostics_without_wall(out / "diagnostics.csv")[:n_rows] == \
        _diagnostics_without_wall(ref / "diagnostics.csv")[:n_rows]
    # after it the steps differ (another criterion), and the end state with them
    with h5py.File(ref / snaps[-1]) as a, h5py.File(out / snaps[-1]) as b:
        assert a["PartType0/Coordinates"][...].tobytes() != b["PartType0/Coordinates"][...].tobytes()
    # the branch killed at its own branch-point checkpoint resumes bit for bit
    again = tmp_path / "again"
    shutil.copytree(out, again)
    first = sorted(list_checkpoints(again))[0]
    assert read_checkpoint(first).state.counters.step == n_rows - 2
    cut_back_to(again, first, snaps)
    assert main(["resume", str(again), "--no-progress"]) == 0
    assert_same_gas(out, again, snaps)


@pytest.mark.parametrize("setting, words", [
    ("run.n_gas=3000", ["run.n_gas", "3000", "cannot change in a branch", "allowed: [sph]"]),
    ("clouds.mach=5.0", ["clouds.mach", "5.0", "cannot change"]),
    ('timestep.integrator="rk2"', ["timestep.integrator", "rk2", "cannot change"]),
    ("output.snapshot_interval_myr=0.01", ["output.snapshot_interval_myr", "cannot change"]),
    ("sph.n_neib=50", ["got no setting that changes", "cloudsph resume DIR --t-end-myr"]),
    ("sph.alpha=-1.0", ["sph.alpha", "-1"]),
])
def test_a_branch_refuses_fixed_keys_and_writes_nothing(reference, tmp_path, capsys, setting, words):
    _, source, _, _ = reference
    out = tmp_path / "refused"
    assert main(["branch", str(source), "--out", str(out), "--set", setting, "--no-progress"]) == 2
    err = capsys.readouterr().err
    for word in words:
        assert word in err, (word, err)
    assert not out.exists()


def test_a_branch_into_its_source_is_refused(reference, capsys):
    _, source, _, _ = reference
    assert main(["branch", str(source), "--out", str(source), "--set", "sph.alpha=0.5"]) == 2
    assert "is the source run" in capsys.readouterr().err
