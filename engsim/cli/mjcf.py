"""``engsim mjcf``: write the MuJoCo model (MJCF) of a system."""

from __future__ import annotations

import sys

from engsim.cli.common import add_input, add_output, add_sim_options, geometry, load, wrote

__all__ = ["register", "run"]


def register(subparsers):
    """Add ``mjcf`` and its options to the top parser's ``subparsers``."""
    p = subparsers.add_parser("mjcf", help="write the MuJoCo model (MJCF) of a system")
    add_input(p)
    add_output(p, "output MJCF file", required=True)
    add_sim_options(p)
    p.add_argument("--gravity", action="store_true",
                   help="gravity on, mounts pre-stretched so the start pose is the static equilibrium")
    p.add_argument("--geometry", help="GEOENG wireframe for the visual (default: the example's, else a box)")
    p.add_argument("--crank-train", action="store_true",
                   help="also build the crank train ([crank_train]) mechanically in its body: the crankshaft on a "
                        "hinge driven by a torque motor from the world (ctrl: N*m), the pistons on slides, the rods as "
                        "length-held tendons, the balance shafts; the body's own mass less the mechanism's mean "
                        "(the gas forces are not in the file: they depend on the crank angle)")
    p.set_defaults(func=run)


def run(args) -> int:
    """Build the MuJoCo model, compile it (fail before writing anything) and write it."""
    from engsim.io.atomic import write_text_atomic
    from engsim.sim.spec import build_spec, to_xml
    system = load(args)
    if args.crank_train:
        from engsim.model.system import require_full
        require_full(system, "engsim mjcf --crank-train")
    curves = system.has_curves and args.mounts == "tendon"  # the curves as tendon stacks
    # issue 12: hydraulic / Maxwell axes as their lumped models (fluid mass on a slide joint, ...), exactly
    dynamic = system.has_dynamic and args.mounts == "tendon" and not (curves or args.gravity)
    if system.has_dynamic:
        from engsim.sim.hydro import lumped_axes, table_axes
        for m, a in table_axes(system):
            sys.stderr.write(f"mjcf: {m}.{a} has a measured table, which is not a time-domain model: written at its "
                             "reference rate (engsim fit-mount fits a lumped model to it)\n")
        if lumped_axes(system) and not dynamic:
            sys.stderr.write("mjcf: the hydraulic/Maxwell axes are written at their reference rates (their lumped "
                             "models are built on the tendon backend without curves or --gravity)\n")
    spec = build_spec(system, mounts=args.mounts, gravity=args.gravity, geometry=geometry(args),
                      timestep=args.timestep, integrator=args.integrator, curves=curves, dynamic=dynamic)
    if args.crank_train:
        from engsim.cli.common import input_path
        from engsim.errors import InputError
        from engsim.io.crank_train import read_crank_train
        from engsim.sim.crank_train import add_crank_train
        path = input_path(args)
        ct = read_crank_train(path, system)
        if ct is None:
            raise InputError("no [crank_train] table: --crank-train builds the crank train", path=str(path),
                             field="crank_train",
                             hint="add [crank_train] with its cylinders, or drop --crank-train")
        add_crank_train(spec, system, ct, drive="servo", timestep=args.timestep)
    spec.compile()  # fail before writing anything
    write_text_atomic(args.output, to_xml(spec))
    wrote([args.output])
    return 0
