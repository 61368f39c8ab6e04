"""Mount-system design: what may change, what must hold, what to optimize (``engsim optimize``).

Design file (TOML; pinned, scripts rely on it)::

    [[variables]]
    name = "mount1.position"        # a parameter name of engsim.parameters, a vector or one entry
    min = [1.25, -0.30, 0.40]       # absolute, in the input file's coordinates and units
    max = [1.40, -0.20, 0.50]       # (one number applies to every entry)

    [[variables]]
    name = "mount3.rates"
    same_as = "mount2.rates"        # linked, not free: mount3's rates are mount2's (free or fixed)

    [[variables]]
    name = "mount4.position"
    mirror_of = "mount1.position"   # linked: mirrored in a plane through the engine's C.G.
    plane = "xz"                    # y -> 2 cg.y - y ("xy": z, "yz": x)

    [[constraints]]
    quantity = "frequency_hz"       # by = "mode" (ascending) or "dominant_dof" (one entry per DOF)
    by = "dominant_dof"
    min = [7, 7, 9, 11, 11, 0]
    max = [100, 100, 11, 14, 14, 18]

    [[constraints]]
    quantity = "dominant_kinetic_energy_percent"
    min = 95                        # one number for every mode, or one per mode / per DOF with `by`

    [[constraints]]
    quantity = "static_deflection"  # |C.G. displacement| per DOF, rates divided by `ratio`
    ratio = 1.5                     # (default: the input's static_ratio, else 1.4; a mount's own always wins)
    gravity = 9.81
    max = [0.025, 0.010, 0.015, 0.02618, 0.06981, 0.02618]

    [[constraints]]
    quantity = "frequency_gap_hz"   # f[i+1] - f[i] of neighbouring modes: one number or 6n - 1
    min = 0.5

    [[constraints]]
    quantity = "idle_isolation_margin"   # firing frequency / (sqrt 2 * highest natural frequency)
    idle_rpm = 750
    cylinders = 6
    min = 1.0

    [[constraints]]
    quantity = "loss_peak_hz"       # forced-response quantities (engsim.studies.optimize.forced), one value:
    mount = "mount1"                #   loss_peak_hz (mount, axis), transmitted_force_n (mount, frequencies_hz,
    axis = "compression"            #   excite = "torque:y"), max_order_mount_force_n (orders, rpm = [start,
    min = 6.0                       #   stop, step], mount; the input's [crank_train])

    [objective]
    maximize = "min_dominant_kinetic_energy_percent"
    # or minimize = "sum_squared_kinetic_energy_deficit" | "torque_roll_axis_misalignment_deg"
    #    (crank_axis = "y"; default: the input's crank_axis) | "idle_mount_force" (idle_rpm, cylinders,
    #    torque_amplitude, harmonics, damping; the torque about the input's crank_axis)
    #    | "transmitted_force_n" | "max_order_mount_force_n" (the keys of those quantities)

    ke_mass = "full"                # or "diagonal" (the KE convention of every KE quantity)

    [optimizer]                     # optional
    effort = "normal"               # or "quick" | "thorough": the defaults of the settings below
    generations = 1                 # of the differential evolution (global phase; normal's default)
    population = 40                 # members per free variable (normal's default)
    polish_iterations = 200         # of each SLSQP polish (local phase)
    polish_starts = 40              # distinct DE members polished briefly (normal's default)

Constraint and objective quantities are SI (Hz, percent, m, rad, N);
variables are in the input file's units (``mount1.dynamic.compression.m_f``: a parameter of a mount's
dynamic model, :mod:`engsim.parameters`).

The dominant DOF of a mode comes from the one-to-one pairing of the 6n
modes with the 6n DOF that maximizes the sum of the paired kinetic-energy
shares (:func:`scipy.optimize.linear_sum_assignment`); the "dominant
kinetic energy" of a mode is its share in its paired DOF (equal to the
largest share of the row when the dominant DOF are all different).

:func:`optimize` runs a seeded differential evolution (scipy, the whole
population solved by one call of the batched kernel, constraints by the
feasibility rules, not penalties) and a multi-start gradient polish (SLSQP on
the variables scaled to [0, 1], the constraints as constraints, the max-min
objective as an epigraph ``max t s.t. KE_i >= t``): a short polish from each of
``polish_starts`` distinct members, then the best distinct ends polished on,
so that the search does not stop in the first basin; when no feasible design
is known after the global phase, a restoration phase (SLSQP minimizing the
largest scaled constraint violation) first.  ``effort`` (``quick``,
``normal``, ``thorough``) sets the defaults of those settings.  Gradients of the
frequencies, full-mass kinetic-energy shares and static deflection come from
:func:`engsim.analysis.sensitivity.sensitivities` (analytic); the other
quantities (torque roll axis, idle mount force, robust corners, the
diagonal-mass KE convention) from central differences over one batched solve.

At an operating point (the tangent model of
:func:`engsim.analysis.operating_point.case_system`, which carries the
preload's stiffness ``K_p`` as ``preload_stiffness``) every quantity is of
``K = K_mounts + K_p`` (non-symmetric: modes of the general eigenproblem,
sensitivities with the left eigenvectors); ``K_p`` and the operating point are
held fixed as the variables change (the equilibrium is not re-solved), so the
gradients are exact for that fixed-preload model, without the implicit term
``d x_eq / d p``.  The static deflection is then that of the static tangent
``(K_mounts / ratio + K_p)^-1 F``, solved at the constraints' ratio.

The same problem without files (the objects of :mod:`engsim.studies.optimize.spec`)::

    spec = DesignSpec(
        variables=[Variable("mount1.rates", min=[1e5, 5e4, 5e4], max=[4e5, 2e5, 2e5]),
                   Variable("mount2.rates", same_as="mount1.rates")],
        constraints=[Constraint("dominant_kinetic_energy_percent", min=60)],
        objective=Objective(maximize="min_dominant_kinetic_energy_percent"))
    result = optimize(system, spec, seed=1)      # result.system, result.feasible, result.objective

:func:`read_design` gives the same kind of :class:`DesignSpec` from a file.

Modules:

- :mod:`engsim.studies.optimize.spec` -- :class:`Constraint`, :class:`Objective`, :class:`OptimizerSettings`,
  :class:`DesignSpec` (and :class:`~engsim.parameters.Variable`), checked without a model
- :mod:`engsim.studies.optimize.binding` -- a spec on one system (:func:`resolve_design`: names, lengths, links)
- :mod:`engsim.studies.optimize.design_file` -- :func:`read_design`, the design file as those objects
- :mod:`engsim.studies.optimize.problem` -- the scaled problem: batched evaluation, constraint rows, Jacobians
- :mod:`engsim.studies.optimize.results` -- :func:`evaluate` and what it and :func:`optimize` give back
- :mod:`engsim.studies.optimize.drivers` -- :func:`optimize`: differential evolution and SLSQP polish
- :mod:`engsim.studies.optimize.robustness` -- :func:`robustness` to mount-rate tolerances
- :mod:`engsim.studies.optimize.forced` -- forced-response quantities (``transmitted_force_n``,
  ``loss_peak_hz``, ``max_order_mount_force_n``), their sensitivities and :func:`minimize_forced`
"""

from engsim.parameters import Variable, VariableSpec, read_variables, variables_parameter_set
from engsim.studies.optimize.binding import ConstraintSpec, ObjectiveSpec, ResolvedDesign, resolve_design
from engsim.studies.optimize.design_file import read_design
from engsim.studies.optimize.drivers import FINALIST_DISTANCE, POLISH_START_DISTANCE, optimize
from engsim.studies.optimize.problem import (FD_STEP, FEASIBILITY_RTOL, REFERENCE_RATIO, DesignProblem,
                                             rate_corners, static_ratios)
from engsim.studies.optimize.results import (ConstraintResult, DesignEvaluation, HistoryPoint, OptimizationResult,
                                             evaluate)
from engsim.studies.optimize.robustness import (TOLERANCE_CORNER_SAMPLE, TOLERANCE_MONTE_CARLO, Robustness,
                                                robustness)
from engsim.studies.optimize.spec import (DEFAULT_CORNERS, DEFAULT_EFFORT, EFFORTS, MAX_ALL_CORNERS_RATES, METHODS,
                                          OBJECTIVES, OPTIMIZER_LIMITS, QUANTITIES, Constraint, DesignSpec, Objective,
                                          OptimizerSettings)
from engsim.util.blas import limited_blas_threads, openblas_controls

__all__ = ["DesignSpec", "Variable", "Constraint", "Objective", "VariableSpec", "ConstraintSpec", "ObjectiveSpec",
           "OptimizerSettings", "ResolvedDesign", "resolve_design", "DesignProblem",
           "ConstraintResult", "DesignEvaluation", "HistoryPoint", "OptimizationResult",
           "read_design", "read_variables", "variables_parameter_set", "evaluate", "optimize", "QUANTITIES",
           "OBJECTIVES", "METHODS", "OPTIMIZER_LIMITS", "EFFORTS", "DEFAULT_EFFORT", "FINALIST_DISTANCE",
           "Robustness", "robustness", "rate_corners",
           "FEASIBILITY_RTOL", "FD_STEP", "REFERENCE_RATIO", "DEFAULT_CORNERS", "MAX_ALL_CORNERS_RATES",
           "TOLERANCE_CORNER_SAMPLE", "TOLERANCE_MONTE_CARLO", "POLISH_START_DISTANCE", "limited_blas_threads"]

# The names of before the split, for the scripts and tests that reach into the problem (not part of the API).
_Problem = DesignProblem
_static_ratios = static_ratios
_openblas_controls = openblas_controls
