"""Configuration: presets, validation messages, overrides, hashing."""

from __future__ import annotations

import pytest

from cloudsph import config as cfgmod
from cloudsph.errors import InputError


def test_every_preset_validates_and_round_trips():
    names = cfgmod.preset_names()
    for required in ["demo", "free-drift", "sod", "sedov", "evrard", "boss-bodenheimer",
                     *(f"model{i}" for i in range(1, 9))]:
        assert required in names
    for name in names:
        cfg = cfgmod.load_config(name)
        again = cfgmod.config_from_toml(cfgmod.to_toml(cfg))
        assert again == cfg
        assert cfgmod.physics_hash(again) == cfgmod.physics_hash(cfg)


@pytest.mark.parametrize("name", [f"model{i}" for i in range(1, 9)])
def test_presets_match_table_4_1(name):
    """Each Table 4.1 preset carries exactly the values of the thesis table (ics.models)."""
    from cloudsph.ics.models import THESIS_MODELS

    row, cfg = THESIS_MODELS[name], cfgmod.load_config(name)
    assert cfg.run.problem == "collision"
    assert (cfg.clouds.mass_msun, cfg.clouds.radius_pc, cfg.clouds.temperature_k) == (
        row.mass_msun, row.radius_pc, row.temperature_k)
    assert cfg.clouds.mach == row.mach and cfg.clouds.icm is row.icm and cfg.box.periodic is row.icm
    assert cfg.clouds.impact_parameter_over_radius == row.impact_parameter_over_r
    assert cfg.run.n_gas == row.n_gas
    assert cfg.eos.kind == row.eos and cfg.eos.temperature_k == row.eos_t0_k


def test_demo_is_a_scaled_model8():
    demo = cfgmod.load_config("demo")
    assert demo.extends == "model8" and demo.clouds.mach == 3.0 and demo.run.n_gas == 36000
    assert demo.eos.kind == "eos_mod" and demo.clouds.mass_msun == 50.0
    # the resolution argument of presets/demo.toml: 2 N_neib m below the slab's 0.32 Msun fragments
    particle_mass = demo.clouds.mass_msun / (demo.run.n_gas / 2)
    assert 2 * demo.sph.n_neib * particle_mass < 0.32


def test_overrides_parse_toml_values_and_bare_words():
    cfg = cfgmod.load_config("model8", ["sph.n_neib=60", "eos.kind=isothermal",
                                        "box.size_pc=[4.0, 2.0, 2.0]", "gravity.quadrupole=false"])
    assert cfg.sph.n_neib == 60 and cfg.eos.kind == "isothermal"
    assert cfg.box.size_pc == (4.0, 2.0, 2.0) and cfg.gravity.quadrupole is False


@pytest.mark.parametrize(
    "override, fragments",
    [
        (["sph.n_neib=3"], ["sph.n_neib", "got 3", "greater than or equal to 8"]),
        (["gravity.theta=1.5"], ["gravity.theta", "got 1.5", "less than or equal to 1"]),
        (["clouds.mass_msun=-5"], ["clouds.mass_msun", "got -5", "greater than or equal to 0.001"]),
        (["sph.n_neib=\"many\""], ["sph.n_neib", "'many'", "integer"]),
        (["eos.kind=ideal"], ["eos.kind", "'ideal'", "isothermal"]),
        (["sph.nneib=50"], ["unknown key", "sph.nneib", "n_neib"]),
        (["nosuchsection.x=1"], ["unknown key", "nosuchsection"]),
    ],
)
def test_bad_values_name_key_value_and_allowed(override, fragments):
    with pytest.raises(InputError) as info:
        cfgmod.load_config("model8", override)
    message = str(info.value)
    assert "\n" not in message
    for fragment in fragments:
        assert fragment in message, message


def test_malformed_and_missing_files(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[run\nproblem = 'sod'\n")
    with pytest.raises(InputError, match="malformed TOML"):
        cfgmod.load_config(str(bad))
    with pytest.raises(InputError, match="does not exist"):
        cfgmod.load_config(str(tmp_path / "missing.toml"))
    with pytest.raises(InputError, match="unknown; allowed: .*model8"):
        cfgmod.load_config("model9")


def test_extends_chain_and_cycle(tmp_path):
    child = tmp_path / "child.toml"
    child.write_text('extends = "demo"\n[run]\nn_gas = 4000\n')
    cfg = cfgmod.load_config(str(child))
    assert cfg.run.n_gas == 4000 and cfg.clouds.mach == 3.0  # demo <- model8
    loop = tmp_path / "loop.toml"
    loop.write_text(f'extends = "{loop}"\n')
    with pytest.raises(InputError, match="cycle"):
        cfgmod.load_config(str(loop))


def test_physics_hash_covers_what_changes_the_trajectory_only():
    """The end time and the checkpoint / diagnostics / picture cadence leave the trajectory alone;
    the snapshot interval does not (the steps land on every snapshot time, and dt_max defaults to
    it), and an explicit dt_max equal to that default is the same physics."""
    base = cfgmod.load_config("model8")
    interval = base.output.snapshot_interval_myr
    same = cfgmod.load_config("model8", ["run.t_end_myr=9.0", "output.checkpoint_every_steps=7",
                                         "output.diagnostics_every_steps=3", "output.picture_epochs_myr=[0.5]",
                                         f"timestep.dt_max_myr={interval!r}"])
    assert cfgmod.physics_hash(base) == cfgmod.physics_hash(same)
    for change in ("sph.alpha=0.5", "output.snapshot_interval_myr=0.2", "timestep.dt_max_myr=0.01"):
        assert cfgmod.physics_hash(base) != cfgmod.physics_hash(cfgmod.load_config("model8", [change])), change


def test_keys_added_after_runs_started_leave_their_physics_hash_alone():
    """Keys added to the config after runs were started default to None (their meaning is the
    old behaviour), so the physics hash of a config that does not set them, which checkpoints
    carry, is the hash of the same config before the keys existed: such runs still resume."""
    added = (("gravity", "multipole_order"), ("timestep", "criterion"), ("timestep", "signal_beta"),
             ("sinks", "subcycle"), ("eos", "dense_temperature_k"), ("eos", "dense_density_g_cm3"))
    for name in cfgmod.preset_names():
        dumped = cfgmod.load_config(name).model_dump(mode="json", exclude_none=True)
        dumped.pop("extends", None)
        # the collision presets set some of these keys (below); a config without them, as the
        # runs started before the keys existed have, must not carry them into its hash
        for section, key in added:
            dumped[section].pop(key, None)
        again = cfgmod.validate(dumped, name).model_dump(mode="json", exclude_none=True)
        for section, key in added:
            assert key not in again[section], f"{name}: {section}.{key} enters the physics hash"


def test_collision_presets_subcycle_sinks_with_the_signal_velocity_step():
    """Models 1-8 and the demo sub-cycle their sinks and take the signal-velocity gas step
    (docs/numerics/sinks.md); the thesis's criterion stays one override away."""
    for name in [f"model{k}" for k in range(1, 9)] + ["demo"]:
        cfg = cfgmod.load_config(name)
        assert cfg.sinks.subcycle is True and cfg.timestep.criterion == "signal_velocity", name
        assert cfg.timestep.signal_beta == 2.0, name
        thesis = cfgmod.load_config(name, ['timestep.criterion="thesis"', "sinks.subcycle=false"])
        assert thesis.timestep.criterion == "thesis" and thesis.sinks.subcycle is False
