"""Pictures and videos, offscreen (Mesa EGL or OSMesa).

- :mod:`engsim.render.gl` -- choose the GL backend *before* mujoco is imported (``select_gl``)
- :mod:`engsim.render.video` -- mode MP4s, axes and mode stills
- :mod:`engsim.render.transient` -- the MP4 of a transient run (a recorded motion played back)

This package imports nothing at import time, so that ``engsim.render.gl``
can set ``MUJOCO_GL`` before ``engsim.render.video`` brings in mujoco.
"""
