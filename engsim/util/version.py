"""engsim's own version: pyproject.toml's ``version`` (tests/test_versions.py checks that they agree).

Re-exported as ``engsim.__version__``; modules inside the package import it from here (a module that
imported the top-level package would import everything above it).
"""

ENGSIM_VERSION = "0.1.0"

__all__ = ["ENGSIM_VERSION"]
