"""A run continued under changed settings: ``cloudsph branch SRC --out NEW --set KEY=VALUE``.

Phantom restarts from any dump with an edited ``.in`` file, GADGET-2 from a snapshot with a new
parameter file (restart flag 2). A branch is the same for a cloudsph run: the newest valid
checkpoint of the source run, evolved on in a new run directory with some evolution settings
changed (e.g. the time-step criterion of a long run, its viscosity or its gravity solver). The
source run is only read.

The new directory is a complete run: the source's snapshots up to the checkpoint (hard links
where the file system allows, copies otherwise), its diagnostics.csv and sinks.csv rows up to the
checkpoint, the new config.toml, a checkpoint at the branch point under the new physics hash, and
run.log lines naming the source, the checkpoint and every changed key. It then evolves, and
resumes, like any run (bitwise from its own checkpoints). It is not bitwise the source's run:
its physics differs from the branch point on.

Keys that define the set-up (the clouds, the box, the particle number and seed) or the layout of
the evolved state (the integrator, block steps, the block-step grid and the snapshot times it
is tied to) cannot change in a branch: :data:`FIXED_SECTIONS`, :data:`FIXED_KEYS`.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from pathlib import Path

from cloudsph import config as cfgmod
from cloudsph import units
from cloudsph.driver.lock import RunLock
from cloudsph.driver.outputs import RunFiles
from cloudsph.driver.progress import RunLog
from cloudsph.driver.rundir import CONFIG_NAME, DIAGNOSTICS_NAME, LOG_NAME, prepare_run_directory, snapshot_name
from cloudsph.errors import InputError
from cloudsph.io.atomic import atomic_path, write_text_atomic
from cloudsph.problems import get_problem
from cloudsph.sinks.history import SINKS_NAME

#: sections a branch keeps as they are: they define the particles the run was set up with
FIXED_SECTIONS = ("clouds", "box", "free_drift", "slab_mode")
#: single keys a branch keeps: the set-up's particles and seed, and what the evolved state's
#: layout or its block-step grid depends on (the grid's top step is dt_max, whose default is the
#: snapshot interval, and the snapshot times are multiples of the interval)
FIXED_KEYS = ("extends", "run.problem", "run.n_gas", "run.seed", "timestep.integrator", "timestep.block",
              "timestep.spare_levels", "timestep.dt_max_myr", "output.snapshot_interval_myr", "sinks.enabled")
ALLOWED = ("[sph], [eos], [gravity], [sinks] but sinks.enabled, [timestep] but integrator, block, "
           "spare_levels and dt_max_myr, [output] but snapshot_interval_myr, and run.t_end_myr")


def _flat(data: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flat(value, name + "."))
        else:
            out[name] = value
    return out


def changed_keys(old: cfgmod.Config, new: cfgmod.Config) -> list[tuple[str, object, object]]:
    """(key, old value, new value) of every dotted key whose resolved value differs; a key unset
    on one side has the value None there."""
    a = _flat(old.model_dump(mode="json"))
    b = _flat(new.model_dump(mode="json"))
    return [(key, a.get(key), b.get(key)) for key in sorted(set(a) | set(b)) if a.get(key) != b.get(key)]


def _is_fixed(key: str) -> bool:
    return key.split(".", 1)[0] in FIXED_SECTIONS or key in FIXED_KEYS


def branch_config(source_config: cfgmod.Config, overrides: list[str], t_end_myr=None):
    """The branch's config and its changes, or one :class:`InputError` naming the first key that
    may not change (with its value and what is allowed), or saying that nothing changes."""
    raw = cfgmod.apply_overrides(source_config.model_dump(mode="json", exclude_none=True), list(overrides))
    if t_end_myr is not None:
        raw.setdefault("run", {})["t_end_myr"] = t_end_myr
    new = cfgmod.validate(raw, "branch config")
    changes = changed_keys(source_config, new)
    for key, before, after in changes:
        if _is_fixed(key):
            raise InputError(f"--set {key}={after!r}: {key} cannot change in a branch (the run has it as "
                             f"{before!r}; it defines the set-up or the evolved state's layout); allowed: "
                             f"{ALLOWED}. Start a new run to change it")
    if not [c for c in changes if c[0] != "run.t_end_myr"]:
        raise InputError("--set: got no setting that changes the run's physics or outputs; allowed: "
                         f"{ALLOWED} (a later end time alone: `cloudsph resume DIR --t-end-myr T`)")
    return new, changes


def _link_or_copy(src: Path, dst: Path) -> None:
    """``dst`` as a hard link to the finished file ``src`` (snapshots are never rewritten in place:
    they are replaced by rename), or an atomic copy where links are not possible."""
    try:
        os.link(src, dst)
    except OSError:
        with atomic_path(dst) as tmp:
            shutil.copyfile(src, tmp)


def _copy_table(src: Path, dst: Path) -> None:
    if src.exists():
        with atomic_path(dst) as tmp:
            shutil.copyfile(src, tmp)


def branch_run(source_dir, out, overrides, *, t_end_myr=None, overwrite: bool = False, progress=None):
    """Continue the run in ``source_dir`` from its newest valid checkpoint in a new run directory
    ``out``, with the ``--set`` strings ``overrides`` applied to its config (module docstring);
    ``t_end_myr``: the branch's end time (default: the source's). Everything is checked before
    ``out`` is created: the source, the changes (:func:`branch_config`), the end time, and that the
    engine accepts the new settings with the checkpoint's state."""
    from cloudsph.simulation import _cut_tables, _drive, _load_run, _restore_rng, check_end_time

    source_dir, out = Path(source_dir), Path(out)
    skipped: list[str] = []
    source_config, loaded = _load_run(source_dir, log=skipped.append)
    if out.resolve() == source_dir.resolve():
        raise InputError(f"--out {out}: is the source run; allowed: a new directory (a later end time "
                         f"alone: `cloudsph resume {source_dir} --t-end-myr T`)")
    config, changes = branch_config(source_config, overrides, t_end_myr)
    state = loaded.state
    config.run.t_end_myr = check_end_time(config.run.t_end_myr, state.time, "run.t_end_myr")
    problem = get_problem(config.run.problem)
    engine = problem.build_engine(config, state)  # refuses settings the state cannot take
    prepare_run_directory(out, overwrite)
    with RunLock(out):
        config_toml = cfgmod.to_toml(config)
        write_text_atomic(out / CONFIG_NAME, config_toml)
        log = RunLog(out / LOG_NAME, echo=False)
        try:
            for note in skipped:
                log(note)
            log(f"branched from {source_dir.resolve()} at t = {units.code_to_myr(state.time):.6g} Myr "
                f"(checkpoint {loaded.path.name}, step {state.counters.step})")
            for key, before, after in changes:
                log(f"branch: {key} = {after!r} (the source run: {before!r})")
            for index in range(int(state.counters.snapshot_index)):
                name = snapshot_name(index)
                if (source_dir / name).exists():
                    _link_or_copy(source_dir / name, out / name)
            _copy_table(source_dir / DIAGNOSTICS_NAME, out / DIAGNOSTICS_NAME)
            _copy_table(source_dir / SINKS_NAME, out / SINKS_NAME)
            _cut_tables(out, state, log)
            rng = _restore_rng(state.rng_state)
            # the branch point under the new physics hash: a branch killed at once resumes from it
            files = RunFiles(out, problem, config_toml, cfgmod.physics_hash(config), config.output, log,
                             state.sinks)
            with contextlib.closing(files):
                files.checkpoint(state, rng, float(state.counters.wall_s))
            return _drive(problem, engine, config, config_toml, state, rng, out, log, progress, fresh=False)
        finally:
            log.close()
