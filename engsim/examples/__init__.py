"""Bundled examples (package data)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["example_path", "EXAMPLES", "DESIGNS"]

_HERE = Path(__file__).parent

#: name -> (input file, geometry file)
EXAMPLES = {
    # the thesis sample run (Appendix A): the engine on four mounts on ground
    "v6-diesel": ("v6-diesel/INPUT.2", "v6-diesel/GEOENG"),
    # the same engine on its cradle, the cradle on its six mounts; cradle mass properties assumed
    "v6-diesel-cradle": ("v6-diesel-cradle/v6-diesel-cradle.toml", "v6-diesel-cradle/GEOENG"),
    # the same with v6-diesel-crank's crank train (every crank-train value assumed), for excitation and orders
    "v6-diesel-cradle-crank": ("v6-diesel-cradle/v6-diesel-cradle-crank.toml", "v6-diesel-cradle/GEOENG"),
    # the V-6 with illustrative progressive mount curves with stops and two WOT load cases (issue 11)
    "v6-diesel-loaded": ("v6-diesel-loaded/v6-diesel-loaded.toml", "v6-diesel-loaded/GEOENG"),
    # INPUT.2 in SAE J670 axes (X forward, Y right, Z down; up = [0, 0, -1]), mount axes as vectors, mm
    "v6-diesel-sae": ("v6-diesel-sae/v6-diesel-sae.toml", "v6-diesel-sae/GEOENG"),
    # INPUT.2 with illustrative hydraulic compression in the two front mounts (loss-angle peak on the bounce
    # mode; issue 12), and the same with a measured-style table for mount2's compression
    "v6-diesel-hydro": ("v6-diesel-hydro/v6-diesel-hydro.toml", "v6-diesel-hydro/GEOENG"),
    "v6-diesel-hydro-table": ("v6-diesel-hydro/v6-diesel-hydro-table.toml", "v6-diesel-hydro/GEOENG"),
    # the hydraulic V-6 whose two hydromounts also have a decoupler (assumed values): amplitude-dependent stiffness
    "v6-diesel-decoupler": ("v6-diesel-hydro/v6-diesel-decoupler.toml", "v6-diesel-hydro/GEOENG"),
    # a transverse inline four with a Lanchester balancer and synthetic pressure curves at idle and full load
    # ([crank_train], the short form; every value assumed); its GEOENG is a box around the powertrain
    "i4-lanchester": ("i4-lanchester/i4-lanchester.toml", "i4-lanchester/GEOENG"),
    # the thesis V-6 (INPUT.2, mm) with a crank train: a 90-degree V-6 diesel, even firing on split pins, pressure
    # curves at idle and full load (the thesis gives no crank-train data: every crank-train value assumed)
    "v6-diesel-crank": ("v6-diesel-crank/v6-diesel-crank.toml", "v6-diesel/GEOENG"),
    # the thesis engine on its four mounts in a mid-size car: a sprung body (bounce, roll, pitch) on four
    # wheels that only bounce, suspension and tyre springs (every vehicle value assumed), a seat rail and a
    # steering column as named points: 13 DOF
    "v6-diesel-vehicle": ("v6-diesel-vehicle/v6-diesel-vehicle.toml", "v6-diesel/GEOENG"),
}

#: name -> design file of ``engsim optimize`` (the examples that have one)
DESIGNS = {
    # rates +-30 % and angles +-15 degrees of INPUT.2's, positions fixed; frequency windows by dominant
    # DOF, dominant KE >= 60 %, static deflection, mode gaps, idle isolation; maximize the worst KE share
    "v6-diesel": "v6-diesel/design.toml",
}

_WHAT = ("input", "geometry", "design")


def example_path(name: str = "v6-diesel", what: str = "input") -> Path:
    """Path of a bundled example's ``"input"``, ``"geometry"`` or ``"design"`` file
    (the design file of ``engsim optimize``: :data:`DESIGNS`).

    Raises OptionError (a ValueError) for an unknown name or ``what``, or an
    example without a design file.
    """
    from engsim.errors import OptionError
    if name not in EXAMPLES:
        raise OptionError(f"unknown example {name!r}; available: {', '.join(EXAMPLES)}")
    if what not in _WHAT:
        raise OptionError(f"unknown example file {what!r}; use {', '.join(_WHAT)}")
    if what == "design":
        if name not in DESIGNS:
            raise OptionError(f"example {name!r} has no design file; examples with one: {', '.join(DESIGNS)}")
        return _HERE / DESIGNS[name]
    return _HERE / EXAMPLES[name][0 if what == "input" else 1]
