"""The analytic core (numpy/scipy; never mujoco).

- :mod:`engsim.analysis.kernel` -- the batched kernel: N systems of n bodies, assembly, modes, KE, statics, forces
- :mod:`engsim.analysis.linear` -- M, K, C, D of one system; undamped and complex modes; normalizations
- :mod:`engsim.analysis.properties` -- elastic axes, torque roll axis, static deflection (with preload), mount forces
- :mod:`engsim.analysis.solution` -- :func:`solve`: every output for one system (the kernel with N = 1)
- :mod:`engsim.analysis.frf` -- damped forced response, transmitted mount forces, idle shake
- :mod:`engsim.analysis.sensitivity` -- analytic derivatives of modes, KE shares, statics, damped modes by any parameter
- :mod:`engsim.analysis.dynamic_stiffness` -- frequency-dependent mounts: K*(f), two-ports, fitted lumped models
- :mod:`engsim.analysis.decoupler` -- the hydromount's decoupler: its free and stop limits, the describing function by amplitude
- :mod:`engsim.analysis.operating_point` -- nonlinear curves: the equilibrium under a load case and its tangent model
- :mod:`engsim.analysis.orders` -- the steady response by engine order over rpm, gyroscopic coupling, Campbell crossings
- :mod:`engsim.analysis.excitation` -- the crank train's free forces, moments and torque reaction by engine order
- :mod:`engsim.analysis.order_tracking` -- order tracking of a time history: each order's amplitude against rpm
- :mod:`engsim.analysis.crank_idle` -- idle shake from the crank train: the response at the firing orders of one rpm
- :mod:`engsim.analysis.participation` -- modal participation of the unit loads at the C.G. in the static response
"""
