"""Simulation defaults shared by the MuJoCo side and the CLI (no mujoco import here,
so the CLI can choose the GL backend before mujoco is imported)."""

MOUNT_BACKENDS = ("tendon", "weld")

#: RK4 at 1 ms: its frequency error for the 16.5 Hz top mode of the bundled
#: example is (omega h)^4/120 ~ 1e-6, far below the 1e-4 target; explicit Euler
#: at 2 ms shifts it by about 0.2 percent.
DEFAULT_TIMESTEP = 1e-3
DEFAULT_INTEGRATOR = "RK4"
