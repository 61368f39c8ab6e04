"""Generate the MuJoCo models kept in this folder from the bundled examples (``make mjcf-models``).

The repository's own script, not part of the library: ``python mjcf/generate.py`` rewrites every file of
:data:`SHIPPED_MODELS`; ``python mjcf/generate.py FILE ...`` only those.  Numbers engsim sets are written
with ``repr`` (round-trip exact), so a file compiles to the model built from its example to round-off;
``tests/test_mjcf.py`` checks exactly that, by meaning (masses, inertias, poses, sites, tendons,
equalities, options), never by the XML's text, which each MuJoCo release prints a little differently.
"""

from __future__ import annotations

import sys
from pathlib import Path

#: file -> bundled example and :func:`engsim.sim.spec.build_spec` options.
SHIPPED_MODELS = {
    "v6-diesel-tendon.xml": {"mounts": "tendon"},
    "v6-diesel-tendon-gravity.xml": {"mounts": "tendon", "gravity": True},
    "v6-diesel-weld.xml": {"mounts": "weld"},
    "v6-diesel-cradle-tendon.xml": {"example": "v6-diesel-cradle", "mounts": "tendon"},
    "v6-diesel-loaded-curves.xml": {"example": "v6-diesel-loaded", "mounts": "tendon", "curves": True,
                                    "gravity": True, "settled": True},
}

HERE = Path(__file__).resolve().parent


def shipped_model_spec(filename: str):
    """The ``mujoco.MjSpec`` of one of :data:`SHIPPED_MODELS`: its example with the wireframe, built by engsim."""
    from engsim.examples import example_path
    from engsim.io import read_geoeng, read_input
    from engsim.sim.spec import build_spec
    options = dict(SHIPPED_MODELS[filename])
    example = options.pop("example", "v6-diesel")
    settled = options.pop("settled", False)
    system = read_input(example_path(example))
    spec = build_spec(system, geometry=read_geoeng(example_path(example, "geometry")), **options)
    if settled:  # start at MuJoCo's own static equilibrium on the curves (the tendons' spring lengths are explicit)
        from engsim.sim.operating import solve_equilibrium
        qpos = solve_equilibrium(spec.compile(), system, None)[0]
        for i, b in enumerate(system.all_bodies):
            body = spec.body(b.name)
            body.pos, body.quat = qpos[7 * i:7 * i + 3], qpos[7 * i + 3:7 * i + 7]
    return spec


def shipped_model_xml(filename: str) -> str:
    """The MJCF text of one of :data:`SHIPPED_MODELS`."""
    from engsim.sim.spec import to_xml
    return to_xml(shipped_model_spec(filename))


def main(argv=None) -> int:
    names = list(argv if argv is not None else sys.argv[1:]) or sorted(SHIPPED_MODELS)
    unknown = [n for n in names if n not in SHIPPED_MODELS]
    if unknown:
        print(f"generate.py: unknown model {unknown[0]!r}; known: {', '.join(sorted(SHIPPED_MODELS))}",
              file=sys.stderr)
        return 2
    for name in names:
        (HERE / name).write_text(shipped_model_xml(name))
        print(f"wrote mjcf/{name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
