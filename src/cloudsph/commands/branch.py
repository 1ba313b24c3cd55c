"""``cloudsph branch SRC --out NEW --set KEY=VALUE``: continue a run under changed settings."""

from __future__ import annotations

from pathlib import Path

from cloudsph import units


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "branch",
        help="continue a run from its newest checkpoint in a new directory, with changed settings",
        description="Continue the run in SRC from its newest valid checkpoint in a new run directory, "
        "with evolution settings changed by --set (as Phantom restarts from a dump with an edited .in "
        "file). SRC is only read. NEW holds SRC's snapshots and table rows up to the checkpoint and "
        "resumes like any run. Set-up keys ([clouds], [box], run.n_gas, run.seed) and the state's layout "
        "(timestep.integrator, block, spare_levels, dt_max_myr, output.snapshot_interval_myr, "
        "sinks.enabled) cannot change.",
    )
    p.add_argument("source", type=Path, metavar="SRC")
    p.add_argument("--out", type=Path, required=True, help="the new run directory")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="change a config key (TOML value syntax); repeatable")
    p.add_argument("--t-end-myr", type=float, default=None, help="end time [Myr] (default: SRC's)")
    p.add_argument("--overwrite", action="store_true", help="replace a run already in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from cloudsph import config as cfgmod
    from cloudsph.branch import branch_run
    from cloudsph.commands.pictures import draw_for_run

    result = branch_run(args.source, args.out, args.overrides, t_end_myr=args.t_end_myr,
                        overwrite=args.overwrite, progress=False if args.no_progress else None)
    if result.interrupted:
        print(f"interrupted at t = {units.code_to_myr(result.time):.6g} Myr; resume with "
              f"`cloudsph resume {args.out}`")
        return 130
    print(f"run finished: {result.steps} steps, {result.snapshots} snapshots in {args.out}")
    draw_for_run(args.out, cfgmod.load_config(str(args.out / "config.toml"), []))
    return 0
