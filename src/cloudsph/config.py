"""Run configuration: TOML in, validated by pydantic, resolved config out.

A configuration is a TOML file (or a named preset from ``cloudsph/presets``), optionally
starting from a preset with a top-level ``extends = "model8"`` key, then overridden by
``--set key.path=value`` options. Every section rejects unknown keys; every numeric field states
its unit in its name or its description; ranges are checked. Any problem raises one
:class:`cloudsph.errors.InputError` naming the key, the value given and what is allowed.
"""

from __future__ import annotations

import hashlib
import importlib.resources
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

import tomli_w
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from cloudsph.errors import InputError
from cloudsph.problems import PROBLEM_NAMES

PositiveFloat = Annotated[float, Field(gt=0)]
NonNegativeFloat = Annotated[float, Field(ge=0)]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False)


class RunSection(_Section):
    """What to run and for how long."""

    problem: Literal[PROBLEM_NAMES] = Field("collision", description="set-up to run")
    t_end_myr: Annotated[float, Field(gt=0, allow_inf_nan=False)] = Field(
        1.0, description="simulated end time [Myr], finite")
    n_gas: Annotated[int, Field(ge=1)] | None = Field(
        None, description="number of gas particles of the set-up (None: the preset's default)"
    )
    seed: Annotated[int, Field(ge=0)] = Field(
        20081, description="seed of the run's numpy.random.Generator"
    )


class OutputSection(_Section):
    """What is written, and how often."""

    snapshot_interval_myr: PositiveFloat = Field(0.05, description="simulated time between snapshots [Myr]")
    checkpoint_every_steps: Annotated[int, Field(ge=1)] = Field(200, description="steps between checkpoints")
    checkpoint_every_wall_s: PositiveFloat = Field(600.0, description="wall-clock seconds between checkpoints [s]")
    keep_checkpoints: Annotated[int, Field(ge=1)] = Field(3, description="number of checkpoints kept")
    diagnostics_every_steps: Annotated[int, Field(ge=1)] = Field(1, description="steps between diagnostics rows")
    progress_every_wall_s: PositiveFloat = Field(
        10.0, description="wall-clock seconds between run.log progress lines [s]")
    picture_epochs_myr: list[NonNegativeFloat] = Field(
        default_factory=list, description="epochs [Myr] of the column-density PNGs drawn when the run ends")
    picture_views: list[Literal["side", "face", "x", "y", "z"]] = Field(
        default_factory=lambda: ["side", "face"],
        description="views of those PNGs: side (along z, collision axis in the plane), face (along x)")
    picture_resolution: Annotated[int, Field(ge=16, le=8192)] = Field(512, description="PNG width [pixels]")


class SPHSection(_Section):
    """SPH scheme (thesis ch. 3)."""

    n_neib: Annotated[int, Field(ge=8, le=1000)] = Field(50, description="neighbours within 2h (thesis: 50)")
    smoothing: Literal["hybrid", "grad_h"] = Field(
        "hybrid", description="h scheme: thesis hybrid (exact N_neib) or grad-h (Price & Monaghan 2007)")
    grad_h_eta: Annotated[float, Field(gt=0.5)] = Field(1.2, description="h = eta (m/rho)^(1/3) for grad-h")
    modified_gradient: bool | None = Field(
        None, description="Thomas & Couchman (1992) kernel gradient; None: on for hybrid, off for grad-h")
    volume_compensation: bool = Field(
        False, description="free-surface volume compensation (eqs. 3.12-3.16): rho / W* within 2h of "
        "the surface of the problem's spheres (evrard; collision with clouds.icm = false; hybrid h, open box)")
    alpha: NonNegativeFloat = Field(1.0, description="artificial viscosity alpha (eq. 3.34, dimensionless)")
    beta: NonNegativeFloat = Field(2.0, description="artificial viscosity beta (eq. 3.34, dimensionless)")
    eta2_factor: PositiveFloat = Field(0.01, description="eta^2 = eta2_factor h_ij^2 (eq. 3.35)")
    balsara: bool = Field(False, description="Balsara (1995) switch (eq. 3.36)")
    viscosity_switch: Literal["none", "morris_monaghan"] = Field(
        "none", description="constant alpha, or Morris & Monaghan (1997) time-dependent alpha")
    alpha_min: NonNegativeFloat = Field(0.1, description="Morris & Monaghan alpha floor")
    alpha_max: NonNegativeFloat = Field(2.0, description="Morris & Monaghan alpha ceiling")
    alpha_decay: PositiveFloat = Field(0.1, description="Morris & Monaghan decay constant l (tau = h / (l c))")
    conductivity_alpha: NonNegativeFloat = Field(
        0.0, description="Price (2008) artificial conductivity alpha_u (0: off)")
    energy_form: Literal["standard", "symmetric"] = Field(
        "standard", description="internal energy equation: eq. 3.37 or the symmetric eq. 3.46 (+ viscous heating)")


class EOSSection(_Section):
    """Equation of state (thesis §4.2.1)."""

    kind: Literal["isothermal", "adiabatic", "polytropic", "eos_b", "eos_mod"] = "eos_mod"
    temperature_k: PositiveFloat = Field(10.0, description="T0 [K]")
    gamma: Annotated[float, Field(gt=1.0)] = Field(5.0 / 3.0, description="adiabatic / polytropic index gamma")
    mean_particle_mass_g: PositiveFloat = Field(4.0e-24, description="mean particle mass m_bar [g]")
    rho_crit_g_cm3: PositiveFloat = Field(1.0e-14, description="EOS-B critical density rho_c [g/cm^3] (eq. 4.9)")
    polytropic_k: PositiveFloat | None = Field(
        None, description="P = K rho^gamma for kind = polytropic (code units); None: EOS-B's adiabatic branch")
    eos_mod_a: NonNegativeFloat = Field(2.1e-19, description="EOS-mod coefficient a [g/cm^3] (eq. 4.15)")
    eos_mod_b: NonNegativeFloat = Field(1.0, description="EOS-mod constant term (eq. 4.15)")
    eos_mod_c: NonNegativeFloat = Field(2.4e10, description="EOS-mod coefficient c [(g/cm^3)^-exponent] (eq. 4.15)")
    eos_mod_exponent: PositiveFloat = Field(2.0 / 3.0, description="EOS-mod density exponent (eq. 4.15)")
    sound_speed: Literal["dp_drho", "isothermal"] = Field(
        "dp_drho", description="signal speed: c^2 = dP/drho, or the thesis's k_B T / m_bar")
    background_pressure: Literal["subtract", "keep"] = Field(
        "subtract", description="EOS-mod: momentum equation with P minus its rho -> 0 floor (see docs/numerics/eos.md)")
    dense_temperature_k: PositiveFloat | None = Field(
        None, description="EOS-mod: T_d [K], the T0 of the B and C terms of eq. 4.15 in gas much denser "
        "than dense_density_g_cm3: T0(rho) = T_d + (T0 - T_d) / (1 + (rho/rho_d)^2), the A/rho floor "
        "keeps T0; must exceed temperature_k / 9 (None: T0 at every density; docs/numerics/eos.md)")
    dense_density_g_cm3: PositiveFloat | None = Field(
        None, description="EOS-mod: rho_d [g/cm^3] of that dense-gas T0 (set with dense_temperature_k)")


class GravitySection(_Section):
    """Tree self-gravity (thesis §3.2)."""

    enabled: bool = True
    theta: Annotated[float, Field(gt=0, le=1)] = Field(0.45, description="opening angle theta_crit (eq. 3.18)")
    quadrupole: bool = Field(True, description="quadrupole moments (eqs. 3.20-3.22)")
    opening: Literal["geometric", "relative", "error"] = Field(
        "geometric", description="opening criterion: theta (eq. 3.18), GADGET-2's relative "
        "G M s^2/d^4 < alpha |a_old|, or its quadrupole-order form G M s^3/d^5 < alpha |a_old| "
        "under a theta = 1 ceiling (docs/numerics/gravity.md)")
    relative_tolerance: PositiveFloat = Field(0.0025, description="GADGET-2 relative criterion alpha")
    error_tolerance: PositiveFloat | None = Field(
        None, description="alpha of opening = 'error' (None: 5e-4, a 99th-percentile force error "
        "no larger than theta = 0.45's)")
    leaf_size: Annotated[int, Field(ge=1, le=64)] = Field(8, description="maximum particles per tree leaf")
    theta_local: Annotated[float, Field(ge=0, lt=1)] = Field(
        0.1, description="far-field Taylor expansion per target group for nodes beyond "
        "r_group / theta_local (0 = plain grouped Barnes-Hut; docs/numerics/gravity.md)")
    method: Literal["walk", "fmm"] = Field(
        "walk", description="solver: grouped tree walk, or dual tree walk with cell-cell "
        "expansions (docs/numerics/gravity.md)")
    multipole_order: Literal[2, 4] | None = Field(
        None, description="highest multipole order of the walk's nodes: 2 = quadrupole (thesis), "
        "4 = octupole + hexadecapole, the same force error at a wider theta (docs/numerics/gravity.md); "
        "None: 2 (and the physics hash of configs without the key is unchanged)")
    local_order: Literal[4, 5, 6] | None = Field(
        None, description="with multipole_order = 4: the far field of each target group as a Taylor "
        "expansion of this order built top-down through the tree (cell-cell terms; 6 with theta = 0.9 "
        "recommended; docs/numerics/gravity.md); None: off (the physics hash of configs without the "
        "key is unchanged)")

    def model_post_init(self, context: Any) -> None:
        """The dual tree walk has no relative opening criterion (no per-target old acceleration)
        and only quadrupoles; order 4 extends the quadrupole walk."""
        if self.method == "fmm" and self.opening != "geometric":
            raise InputError(f"key 'gravity.method': got 'fmm' with gravity.opening = "
                             f"{self.opening!r}; allowed: method 'fmm' only with opening "
                             "'geometric' (or method 'walk')")
        if self.multipole_order == 4 and (self.method != "walk" or not self.quadrupole):
            raise InputError(f"key 'gravity.multipole_order': got 4 with gravity.method = "
                             f"{self.method!r}, gravity.quadrupole = {self.quadrupole}; allowed: "
                             "4 only with method 'walk' and quadrupole true (or 2)")
        if self.local_order is not None and (self.multipole_order != 4
                                             or self.opening != "geometric"):
            raise InputError(f"key 'gravity.local_order': got {self.local_order} with "
                             f"gravity.multipole_order = {self.multipole_order}, gravity.opening = "
                             f"{self.opening!r}; allowed: only with multipole_order 4 and opening "
                             "'geometric' (or None)")


class TimestepSection(_Section):
    """Integrator and time steps (thesis §3.4)."""

    integrator: Literal["kdk", "rk2"] = Field("kdk", description="kick-drift-kick leapfrog or thesis RK2")
    courant_factor: Annotated[float, Field(gt=0, le=2)] = Field(
        0.3, description="safety factor of the Courant criterion (eq. 3.48)")
    force_factor: Annotated[float, Field(gt=0, le=2)] = Field(
        0.25, description="safety factor of the force criterion (eq. 3.49)")
    viscous_factor: Annotated[float, Field(gt=0, le=2)] = Field(
        0.3, description="safety factor of the viscous criterion (eq. 3.50)")
    thesis_prefactor: bool = Field(False, description="thesis dt = 0.02 min(dt_CFL, dt_a, dt_V), unit factors")
    velocity: Literal["relative", "absolute"] = Field(
        "relative", description="v_i in eqs. 3.48/3.50: max_j |v_ij| (Galilean invariant) or the thesis's |v_i|")
    block: bool = Field(True, description="hierarchical block time steps (§3.4.3)")
    spare_levels: Annotated[int, Field(ge=0, le=40)] = Field(
        15, description="block levels below the finest needed at the start (thesis: 15)")
    neighbour_limiter: bool = Field(True, description="Saitoh & Makino (2009) neighbour limiter")
    limiter_levels: Annotated[int, Field(ge=1, le=10)] = Field(2, description="largest level difference of neighbours")
    dt_max_myr: PositiveFloat | None = Field(
        None, description="largest allowed time step [Myr]; None (default): "
        "output.snapshot_interval_myr (outputs stay on the block grid); part of the physics hash")
    criterion: Literal["thesis", "signal_velocity"] | None = Field(
        None, description="gas step: 'thesis' (eqs. 3.48-3.50), or 'signal_velocity': C_cfl h / max_j "
        "(c_i + c_j - beta w_ij) over approaching pairs and eq. 3.49 (Monaghan 1997, GADGET-2, Phantom); "
        "None: 'thesis'")
    signal_beta: NonNegativeFloat | None = Field(
        None, description="beta of the signal velocity c_i + c_j - beta w_ij; None: 3 (GADGET-2)")


class SinksSection(_Section):
    """Sink particles (thesis §4.2.4)."""

    enabled: bool = True
    density_g_cm3: PositiveFloat | Literal["resolution"] = Field(
        1.0e-12, description="sink creation density rho_sink [g/cm^3] (thesis: 1e-12), or \"resolution\": "
        "where N_neib particles at T0 first pass the thermal creation check (docs/numerics/sinks.md)")
    radius_pc: PositiveFloat | None = Field(None, description="R_sink [pc]; None: eq. 4.23")
    min_separation_h: PositiveFloat = Field(2.0, description="minimum separation of new sinks [units of h]")
    inner_radius_pc: NonNegativeFloat = Field(0.0, description="unconditional accretion radius [pc]")
    softening_pc: PositiveFloat | None = Field(
        None, description="sink softening length h [pc] of the M4 kernel (support 2h); None: R_sink / 2, "
        "so the sink is an exact point mass outside its accretion radius")
    merge_radius_pc: NonNegativeFloat | Literal["sink_radius"] | None = Field(
        None, description="bound sink pairs closer than this merge into one sink [pc]; "
        "'sink_radius': R_sink; None or 0: never (the thesis; Phantom's default)")
    subcycle: bool | None = Field(
        None, description="sink-sink gravity on its own sub-steps inside each block step (gas-sink "
        "forces kicked once per block step, as Phantom's substepping); None or false: off, the sink "
        "orbit criterion sets the block step")
    inner_fraction: Annotated[float, Field(ge=0, le=1)] | None = Field(
        None, description="inner radius of unconditional accretion as a fraction of R_sink "
        "(Phantom's f_acc, 0.8 there); None: inner_radius_pc alone")
    inner_owner: Literal["nearest", "most_bound"] | None = Field(
        None, description="sink that takes gas inside the inner radius of several sinks: the nearest "
        "(None, default) or the one it is most bound to (BBP95's rule for competing sinks)")
    bound_to: Literal["sink", "group"] | None = Field(
        None, description="accreted gas must be bound to the sink (None, default), or 'group': gas "
        "bound to a group of sinks closer than R_sink to each other goes to its most-bound member")
    bound_potential: Literal["softened", "point_mass"] | None = Field(
        None, description="potential of the accretion test 'bound to the sink': the M4-softened pair "
        "potential (None, default) or -G (M + m) / r (Phantom's test)")


class BoxSection(_Section):
    """Boundaries."""

    periodic: bool = Field(True, description="periodic cuboid box (else open boundaries)")
    size_pc: tuple[PositiveFloat, PositiveFloat, PositiveFloat] | None = Field(
        None, description="box sides [pc]; None: from the set-up (§4.2.2)"
    )
    shape: Literal["cuboid", "cube"] = Field(
        "cuboid", description="collision box: 4(R + eta h_B) x 2(R + eta h_B)^2, or DRAGON's cube of side "
        "4(R + eta h_B) (§4.2.2, eq. 4.20)")


class CloudsSection(_Section):
    """The two colliding Bonnor-Ebert clouds (thesis ch. 4, Table 4.1).

    ``temperature_k`` is the cloud temperature of Table 4.1: it sets the clouds' isothermal sound
    speed (their BE structure and the Mach number). The EOS's own T0 is ``eos.temperature_k``:
    the same for EOS-B, 10 K for EOS-mod (docs/numerics/eos.md). ``run.n_gas`` is the number of
    gas particles in both clouds together (Table 4.1's N_gas).
    """

    mass_msun: Annotated[float, Field(ge=1e-3, le=1e7)] = Field(
        50.0, description="mass of each cloud [Msun] (1e-3 up to 1e7 Msun)")
    radius_pc: Annotated[float, Field(ge=1e-4, le=1e4)] = Field(
        0.8, description="radius of each cloud [pc] (1e-4 pc = 21 AU up to 10 kpc)")
    temperature_k: PositiveFloat = Field(54.0, description="cloud temperature [K] (Table 4.1)")
    xi_b: Annotated[float, Field(ge=1e-3, le=1e4)] = Field(
        3.0, description="dimensionless BE boundary radius xi_B (1e-3 to 1e4; critical: 6.451)")
    icm: bool = Field(True, description="confine the clouds with ICM pressure particles (§4.1.2)")
    envelope_eta: Annotated[float, Field(gt=0, le=100)] = Field(
        3.0, description="ICM envelope thickness in units of h_B (at most 100)")
    mach: NonNegativeFloat = Field(3.0, description="pre-collision Mach number of each cloud")
    impact_parameter_over_radius: NonNegativeFloat = Field(0.0, description="impact parameter b / R along y")
    settle_fraction: Annotated[float, Field(ge=0, le=100)] = Field(
        0.5, description="settling time in sound-crossing times (§4.1.2; at most 100)")
    settle_damping_time: Annotated[float, Field(ge=1e-3, le=1e3)] = Field(
        0.1, description="velocity damping time of the settling run [sound-crossing times R / a0] "
        "(1e-3 to 1e3)")
    rotation_omega_per_myr: NonNegativeFloat = Field(0.0, description="solid-body rotation rate [rad/Myr]")
    turbulence_mach: NonNegativeFloat = Field(0.0, description="rms turbulent Mach number")
    turbulence_power_index: PositiveFloat = Field(4.0, description="P(k) ~ k^-n of the turbulent field")


class FreeDriftSection(_Section):
    """The stand-in problem: free particles drifting in a periodic box (no forces).

    Exists to exercise the I/O, checkpoint and restart machinery; it is not physics.
    """

    box_size_pc: PositiveFloat = Field(1.0, description="side of the periodic cube [pc]")
    speed_kms: PositiveFloat = Field(1.0, description="rms particle speed [km/s]")
    dt_myr: PositiveFloat = Field(0.01, description="fixed time step [Myr]")


class SlabModeSection(_Section):
    """The controlled problem: one mode on an isothermal, pressure-confined sech^2 slab."""

    midplane_density_g_cm3: PositiveFloat = Field(1.0e-20, description="mid-plane density rho_c [g/cm^3]")
    kh: PositiveFloat = Field(0.5, description="seeded wavenumber k H (dimensionless)")
    truncation_over_h: PositiveFloat = Field(1.5, description="slab surface z_b / H (dimensionless)")
    wavelengths_across: Annotated[int, Field(ge=2)] = Field(2, description="periodic sides in wavelengths (>= 2)")
    particles_per_2h: PositiveFloat = Field(4.0, description="2H / mid-plane particle spacing")
    icm_thickness_over_h: PositiveFloat = Field(5.0, description="ICM layer between slab images / H")
    amplitude: NonNegativeFloat = Field(0.02, description="seeded delta Sigma / Sigma (dimensionless)")


class Config(BaseModel):
    """A complete, validated run configuration."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True)

    extends: str | None = Field(None, description="preset this config starts from")
    run: RunSection = Field(default_factory=RunSection)
    output: OutputSection = Field(default_factory=OutputSection)
    sph: SPHSection = Field(default_factory=SPHSection)
    eos: EOSSection = Field(default_factory=EOSSection)
    gravity: GravitySection = Field(default_factory=GravitySection)
    timestep: TimestepSection = Field(default_factory=TimestepSection)
    sinks: SinksSection = Field(default_factory=SinksSection)
    box: BoxSection = Field(default_factory=BoxSection)
    clouds: CloudsSection = Field(default_factory=CloudsSection)
    free_drift: FreeDriftSection = Field(default_factory=FreeDriftSection)
    slab_mode: SlabModeSection = Field(default_factory=SlabModeSection)


# --------------------------------------------------------------------------------------------
# loading, overriding, printing


def preset_names() -> list[str]:
    """Names of the shipped presets (``cloudsph run NAME``)."""
    root = importlib.resources.files("cloudsph") / "presets"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def _preset_text(name: str) -> str:
    root = importlib.resources.files("cloudsph") / "presets"
    resource = root / f"{name}.toml"
    if not resource.is_file():
        raise InputError(
            f"model {name!r}: unknown; allowed: {', '.join(preset_names())}, or a path to a .toml file"
        )
    return resource.read_text(encoding="utf-8")


def _parse_toml(text: str, source: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{source}: malformed TOML: {exc}") from None


def _deep_merge(base: dict, override: dict) -> dict:
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def _raw_from_source(source: str, seen: tuple = ()) -> dict:
    """Raw (unvalidated) dict of a preset name or TOML path, with ``extends`` chains resolved."""
    path = Path(source)
    if source.endswith(".toml") or path.exists():
        if path.is_dir():
            raise InputError(f"config file: got {source}, which is a directory; allowed: a TOML file")
        if not path.is_file():
            raise InputError(f"config file {source}: does not exist")
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise InputError(f"config file {source}: cannot be read: {exc}") from None
        except UnicodeDecodeError as exc:
            raise InputError(f"config file {source}: not a text file (TOML must be UTF-8: byte "
                             f"{exc.start} is not): allowed: a TOML configuration") from None
        raw = _parse_toml(text, f"config file {source}")
    else:
        raw = _parse_toml(_preset_text(source), f"preset {source}")
    parent = raw.get("extends")
    if parent is not None:
        if not isinstance(parent, str):
            raise InputError(f"{source}: key 'extends': got {parent!r}; allowed: a preset name")
        if parent in seen:
            raise InputError(f"{source}: key 'extends': cycle through {parent!r}")
        raw = _deep_merge(_raw_from_source(parent, seen + (source,)), raw)
        raw["extends"] = parent
    return raw


def _parse_override(item: str) -> tuple[list[str], Any]:
    if "=" not in item:
        raise InputError(f"--set {item!r}: expected key.path=value")
    key, value_text = item.split("=", 1)
    key = key.strip()
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise InputError(f"--set {item!r}: bad key path {key!r}")
    try:
        value = tomllib.loads(f"v = {value_text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = value_text.strip()  # bare words are strings: --set eos.kind=isothermal
    return parts, value


def apply_overrides(raw: dict, overrides: list[str]) -> dict:
    """Apply ``key.path=value`` overrides (values parsed as TOML, bare words as strings)."""
    raw = _deep_merge(raw, {})
    for item in overrides:
        parts, value = _parse_override(item)
        node = raw
        for part in parts[:-1]:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise InputError(f"--set {item!r}: {part!r} is not a section")
            node = child
        node[parts[-1]] = value
    return raw


def _format_validation_error(exc: ValidationError, source: str) -> str:
    errors = exc.errors()
    first = errors[0]
    loc = ".".join(str(p) for p in first["loc"]) or "(top level)"
    value = first.get("input")
    if first["type"] == "extra_forbidden":
        section_loc = first["loc"][:-1]
        model = Config
        for part in section_loc:
            model = model.model_fields[part].annotation
        allowed = ", ".join(model.model_fields)
        message = f"{source}: unknown key {loc!r} (value {value!r}); allowed keys here: {allowed}"
    else:
        field_loc = _field_loc(first["loc"])
        field = _field_info(field_loc)
        same_field = [e for e in errors if _field_loc(e["loc"]) == field_loc]
        if field is not None and (len(same_field) > 1 or len(field_loc) < len(first["loc"])):
            # a union or a container: pydantic reports one error per branch, named by internal
            # type names; state the field's whole rule instead
            errors = [e for e in errors if _field_loc(e["loc"]) != field_loc] + [first]
            loc = ".".join(field_loc)
            value = _value_at(exc, field_loc, value)
            message = f"{source}: key {loc!r}: got {value!r}; allowed: {_allowed(field)}"
        else:
            message = f"{source}: key {loc!r}: got {value!r}; {first['msg'].lower()}"
        if field is not None and field.description:
            message += f" ({field.description})"
    if len(errors) > 1:
        message += f" [and {len(errors) - 1} more problem(s)]"
    return message


def _field_info(loc):
    model = Config
    info = None
    for part in loc:
        if not isinstance(part, str) or not (isinstance(model, type) and issubclass(model, BaseModel)):
            return info
        if part not in model.model_fields:
            return None
        info = model.model_fields[part]
        model = info.annotation
    return info


def _field_loc(loc) -> tuple:
    """The part of a pydantic error location that names configuration keys."""
    model, out = Config, []
    for part in loc:
        if not (isinstance(model, type) and issubclass(model, BaseModel)) or part not in model.model_fields:
            break
        out.append(part)
        model = model.model_fields[part].annotation
    return tuple(out)


def _value_at(exc: ValidationError, field_loc, fallback):
    node = getattr(exc, "_cloudsph_raw", None)
    for part in field_loc:
        if not isinstance(node, dict) or part not in node:
            return fallback
        node = node[part]
    return node


def _allowed(field) -> str:
    from cloudsph.config_types import describe

    return describe(field.annotation, field.metadata)


def _reject_string_coercion(raw: dict, source: str, model=None, prefix: str = "") -> None:
    """One rule for strings: a string is never read as a number or a boolean.

    ``--set gravity.enabled=yes`` (a bare word, hence the string "yes") and ``enabled = "yes"``
    in a file are refused rather than silently taken as true.
    """
    from cloudsph.config_types import accepts_string

    model = model or Config
    for key, value in raw.items():
        field = model.model_fields.get(key) if isinstance(key, str) else None
        if field is None:
            continue  # unknown keys are reported by pydantic
        ann = field.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            if isinstance(value, dict):
                _reject_string_coercion(value, source, ann, f"{prefix}{key}.")
            continue
        if isinstance(value, str) and not accepts_string(ann, value):
            msg = (f"{source}: key '{prefix}{key}': got the string {value!r}; allowed: "
                   f"{_allowed(field)} (strings are never converted: write true/false and "
                   "numbers without quotes)")
            if field.description:
                msg += f" ({field.description})"
            raise InputError(msg)


def validate(raw: dict, source: str = "config") -> Config:
    """Validate a raw dict into a :class:`Config` or raise one clear :class:`InputError`."""
    _reject_string_coercion(raw, source)
    try:
        return Config.model_validate(raw)
    except ValidationError as exc:
        exc._cloudsph_raw = raw
        raise InputError(_format_validation_error(exc, source)) from None


def load_config(source: str, overrides: list[str] | None = None) -> Config:
    """Load a preset name or a TOML path, apply ``--set`` overrides, validate."""
    raw = apply_overrides(_raw_from_source(source), overrides or [])
    return validate(raw, source=f"config {source}")


def config_from_toml(text: str, source: str = "config") -> Config:
    """Validate a resolved TOML string (as saved in run directories and snapshots)."""
    return validate(_parse_toml(text, source), source=source)


def to_toml(config: Config) -> str:
    """The fully resolved configuration as TOML (``None`` values omitted)."""
    data = config.model_dump(mode="json", exclude_none=True)
    return tomli_w.dumps(data)


def physics_hash(config: Config) -> str:
    """SHA-256 of everything that determines the trajectory of a run.

    Every section but ``[output]``, plus the two output settings that change the trajectory: the
    snapshot interval (the steps synchronise at every snapshot time) and the resolved
    ``timestep.dt_max_myr`` (whose default is that interval). The end time and the other output
    settings (checkpoint and diagnostics cadence, pictures) are excluded, so a run may be resumed
    with a later end time and still match its checkpoints.
    """
    data = config.model_dump(mode="json", exclude_none=True)
    interval = config.output.snapshot_interval_myr
    # the resolved dt_max always last in its table, whether given or defaulted (the TOML text,
    # hence the hash, follows key order; for configs that set no key after it this is the hash
    # checkpoints have always carried)
    data["timestep"].pop("dt_max_myr", None)
    data["timestep"]["dt_max_myr"] = interval if config.timestep.dt_max_myr is None else config.timestep.dt_max_myr
    data["snapshot_interval_myr"] = interval
    data.pop("output", None)
    data.pop("extends", None)
    data["run"].pop("t_end_myr", None)
    return hashlib.sha256(tomli_w.dumps(data).encode()).hexdigest()


def physics_hash_v1(config: Config) -> str:
    """The physics hash of checkpoints of state layout 1 (which left out the snapshot interval
    and the default dt_max): used only to match such checkpoints to their run's config."""
    data = config.model_dump(mode="json", exclude_none=True)
    data.pop("output", None)
    data.pop("extends", None)
    data["run"].pop("t_end_myr", None)
    return hashlib.sha256(tomli_w.dumps(data).encode()).hexdigest()
