"""What an input file may hold and cost: every limit and range the readers apply, with why.

The readers (:mod:`engsim.io.legacy`, :mod:`engsim.io.toml_input`) refuse a
value outside these with a one-line :class:`~engsim.errors.InputError` that
names the file, line, field, the limit and this module's constant.  Ranges are
in SI (the TOML ``mm`` units are converted first).
"""

from __future__ import annotations

__all__ = ["MAX_INPUT_BYTES", "MAX_MOUNTS", "MAX_BODIES", "MAX_NESTING", "MAX_GEOMETRY_ITEMS", "MAX_STUDY_CASES", "MAX_HELD_CASES",
           "MAGNITUDE_MIN", "MAGNITUDE_MAX", "LENGTH_MAX", "ANGLE_MAX_DEG", "INERTIA_RATIO_MIN",
           "RATIO_MIN", "RATIO_MAX"]

#: Largest input file read, bytes (checked with ``os.stat`` before reading,
#: and the read itself stops one byte past it).  A TOML file of 20,000
#: mounts as ``engsim convert`` writes it (comments included) is 6.8 MB and
#: its legacy form 2.7 MB; 64 MiB takes 100,000 mounts in either, and keeps
#: anything that is not an input (a disk image, a log) out of memory.
MAX_INPUT_BYTES = 64 * 2**20

#: Most mounts (and legacy cradle mounts) in one file.  The cost of reading
#: and assembling is linear in the mounts; 100,000 is five times the 20,000
#: that the speed target asks for and far above any real vehicle (tens).
MAX_MOUNTS = 100_000

#: Most bodies in one file.  A system of n bodies has 6n DOF and its dense
#: eigen-solves cost (6n)^3: 200 bodies (1,200 DOF) solve in about a second;
#: real engine installations have a handful (engine, cradle, subframe, cab).
MAX_BODIES = 200

#: Deepest nesting of TOML arrays and inline tables.  engsim's own keys need
#: 2 (the inertia matrix); tomllib recurses once per level and would hit
#: Python's recursion limit near 300 levels, so deeper input is refused first.
MAX_NESTING = 32

#: Most cases in one design study (DOE levels x Monte Carlo samples), checked before any is made.  A fresh
#: run of one analytic study is streamed a chunk at a time (its memory does not grow with the study: about
#: 200 MB at 10,000,000 cases with the summary alone) and writes about 1.2 KB of results per case with the
#: full outputs (12 GB at 10,000,000 cases); the limit bounds the disk and the time (about 15 us a case on the
#: 2-core development machine), not the memory.
MAX_STUDY_CASES = 100_000_000

#: Most cases of the runs that hold every case in memory while they run (about 2 KB a case): a resumed run,
#: several studies in one batch, a study beside input files, verified or animated cases.  A fresh run of one
#: analytic study alone is streamed and takes up to MAX_STUDY_CASES.
MAX_HELD_CASES = 2_000_000

#: Most points and pen moves in a GEOENG wireframe (the bundled one has 29
#: and 46); the renderer draws each segment, so this bounds its cost.
MAX_GEOMETRY_ITEMS = 1_000_000

#: Range of the positive physical scales, SI: masses (kg), weights (N),
#: gravity (m/s^2), principal moments of inertia (kg m^2) and every non-zero
#: rate (N/m) and damping (N s/m, N/m).  The analysis multiplies and divides
#: up to about six such factors (a rate times two lever arms over a mass,
#: squared frequencies times mode amplitudes, a weight over a rate times the
#: static ratio): with each inside 1e-20..1e20 every product stays inside
#: 1e-150..1e150, far from the overflow (1.8e308) and underflow (2.2e-308)
#: of double precision.  The range is wide: the limit tests of the "one
#: general model" issue (mounts scaled by 1e6 or 1e-13, a cradle of 3e7 kg)
#: read as they are.
MAGNITUDE_MIN = 1e-20
MAGNITUDE_MAX = 1e20

#: Largest coordinate (C.G., mount position), m.  Lever arms enter the
#: stiffness squared (1e12 m^2 at most), and at 1e6 m a coordinate still
#: resolves 1e-10 m, far below any mount offset.
LENGTH_MAX = 1e6

#: Largest magnitude of an angle, degrees (mount orientation, principal-axis
#: angles): one turn either way describes every orientation; more is a typo.
ANGLE_MAX_DEG = 360.0

#: Smallest principal moment of inertia relative to the largest.  The
#: eigenvalues of the tensor carry an error of about 1e-16 of the largest, so
#: below 1e-12 the smallest moment (and whether the tensor is positive
#: definite at all) is lost in round-off; a thin rod of 1 mm x 1 m has 1e-6.
INERTIA_RATIO_MIN = 1e-12

#: Range of the dynamic/static stiffness ratio of ``engsim solve --ratio``
#: (ENGSIM's factor that divides the rates for the static deflection; real
#: elastomers give 1 to 3).  1e-6..1e6 keeps the static deflection a finite
#: number for every model inside the ranges above.
RATIO_MIN = 1e-6
RATIO_MAX = 1e6
