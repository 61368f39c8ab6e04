"""The MuJoCo side: the physics engine that cross-validates the analytic results.

The model and its elements:

- :mod:`engsim.sim.spec` -- the MuJoCo model (MjSpec) of a system: one free body per rigid body; MJCF export
- :mod:`engsim.sim.elements` -- the axis tags of element names (``foreaft``) and the anchor length, once
- :mod:`engsim.sim.curves` -- mount curves built exactly as tendon stacks
- :mod:`engsim.sim.lumped` -- hydraulic and Maxwell mount axes built exactly (internal bodies, tendons)
- :mod:`engsim.sim.mjcf_file` -- an existing MJCF file checked as it is
- :mod:`engsim.sim.defaults` -- integrator, timestep and mount backends
- :mod:`engsim.sim.crank_train` -- the crank train built mechanically (crankshaft, pistons, rods, balance shafts)

Running it:

- :mod:`engsim.sim.integrator` -- the integrators' stability limits, the step limit and the timestep checks
- :mod:`engsim.sim.rollout` -- batched rollouts in analytic coordinates, divergence detection
- :mod:`engsim.sim.operating` -- load cases in MuJoCo: per-body wrenches, equilibria, mount kinematics
- :mod:`engsim.sim.identify` -- sine fit, FFT peak, ERA, MAC (numpy/scipy only)

The checks against the analytic model, typed results:

- :mod:`engsim.sim.verify` -- the three-way check (linearized, free vibration, blind ERA) and its result
- :mod:`engsim.sim.verify_options` -- its options, tolerances and run lengths
- :mod:`engsim.sim.statics` -- the statics check under gravity
- :mod:`engsim.sim.forced` -- the forced-response check
- :mod:`engsim.sim.case_check` -- MuJoCo at the operating point of a load case
- :mod:`engsim.sim.hydro` -- the sine dwell of frequency-dependent mounts
- :mod:`engsim.sim.verify_orders` -- the crank train's checks: held fixed (the excitation), free (the orders)

- :mod:`engsim.sim.transient` -- transient events (tip-in, start, shift, road input) in the time domain
- :mod:`engsim.sim.stages` -- a transient run's loads and base motion at every RK4 stage, velocity jumps exact
"""
