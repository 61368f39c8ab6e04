"""The MuJoCo side: the physics engine that cross-validates the analytic results.

- :mod:`engsim.sim.spec` -- the MuJoCo model (MjSpec) of a system: one free body per rigid body; MJCF export
- :mod:`engsim.sim.rollout` -- batched rollouts in analytic coordinates, divergence detection
- :mod:`engsim.sim.identify` -- sine fit, FFT peak, ERA, MAC (numpy/scipy only)
- :mod:`engsim.sim.verify` -- the checks against the analytic model, typed results
- :mod:`engsim.sim.defaults` -- integrator, timestep and mount backends
"""
