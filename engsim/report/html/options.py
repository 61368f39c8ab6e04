"""What the design report holds and where it came from: its options, its provenance, and the summary of a page.

- :class:`ReportOptions` -- what the page holds and how the analyses run
- :class:`Provenance` / :func:`provenance` -- version, input name and SHA-256, date, command line
- :class:`ReportResult` -- the sections of a page, its verdict, its size
"""

from __future__ import annotations

import datetime as _dt
import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from engsim.errors import OptionError
from engsim.report.html.page import finite

__all__ = ["ReportOptions", "Provenance", "provenance", "ReportResult"]


@dataclass(frozen=True)
class ReportOptions:
    """What ``engsim report`` puts on the page.

    Attributes
    ----------
    ratio : float or None -- dynamic / static stiffness ratio of the static deflection (None: the file's)
    excitations : tuple of str -- unit loads of the FRF sections (``engsim frf --excite`` syntax)
    fmin, fmax : float, Hz -- FRF range
    n_frequencies : int or None -- FRF points (default: ``engsim frf``'s grid)
    damping : str -- ``both``, ``viscous``, ``structural``, ``none``
    idle_rpm : float or None -- idle speed of the idle-shake table (None: no table)
    cylinders, harmonics : int; torque_amplitude : tuple of float, N*m
    picture : bool -- the torque roll axis / elastic axes picture (MuJoCo offscreen rendering)
    verify : engsim.sim.verify.VerifyOptions or None -- run the MuJoCo cross-validation
    videos : bool -- embed one MP4 per mode; ``webm``: also WebM/VP9 (for browsers without H.264)
    video_width, video_height, video_fps, video_cycles -- the embedded videos
    geometry : engsim.render.video.Geometry or None -- wireframe of the picture and videos
    design : engsim.studies.optimize.DesignSpec or None -- the design file's targets evaluated here
    case : str or None -- a load case: the page describes that operating point (``solve --case``'s
        tangent model; the FRF, idle shake, picture and videos on the same tangent, as ``frf --case``)
    orders_rpm : (start, stop, step) rpm -- with a crank train: the speeds of the Campbell diagram and the
        mount forces by order (:func:`engsim.analysis.orders.rpm_range`)
    orders : tuple of float or None -- with a crank train: the engine orders (None: the crank train's
        default orders, :func:`engsim.analysis.excitation.default_orders`)
    excitation_rpm : float or None -- with a crank train: the speed of the excitation table (None: ``idle_rpm``,
        else the start of ``orders_rpm``)
    """

    ratio: float | None = None
    excitations: tuple = ("torque:crank",)
    fmin: float = 1.0
    fmax: float = 50.0
    n_frequencies: int | None = None
    damping: str = "both"
    idle_rpm: float | None = None
    cylinders: int = 6
    harmonics: int = 3
    torque_amplitude: tuple = (100.0,)
    picture: bool = True
    verify: object = None
    videos: bool = False
    webm: bool = False
    video_width: int = 640
    video_height: int = 360
    video_fps: int = 24
    video_cycles: float = 2.0
    geometry: object = None
    design: object = None
    case: str | None = None
    orders_rpm: tuple = (600.0, 6000.0, 25.0)
    orders: tuple | None = None
    excitation_rpm: float | None = None

    def __post_init__(self):
        if self.ratio is not None and not (finite(self.ratio) and self.ratio > 0):
            raise OptionError(f"ratio must be a positive number, got {self.ratio!r}")
        if isinstance(self.excitations, str):
            object.__setattr__(self, "excitations", (self.excitations,))
        object.__setattr__(self, "excitations", tuple(self.excitations))
        if not self.excitations:
            raise OptionError("give at least one excitation (e.g. torque:y)")
        if not (finite(self.fmin) and finite(self.fmax) and 0 < self.fmin < self.fmax):
            raise OptionError(f"the FRF range needs 0 < fmin < fmax, got {self.fmin!r} .. {self.fmax!r}")
        amps = self.torque_amplitude
        object.__setattr__(self, "torque_amplitude", tuple(float(a) for a in np.atleast_1d(amps)))
        rng = tuple(self.orders_rpm)
        if len(rng) != 3 or not all(finite(v) for v in rng) or not 0 < rng[0] <= rng[1] or not rng[2] > 0:
            raise OptionError(f"orders_rpm must be (start, stop, step) with 0 < start <= stop and step > 0, got "
                              f"{self.orders_rpm!r}")
        object.__setattr__(self, "orders_rpm", tuple(float(v) for v in rng))
        if self.orders is not None:
            object.__setattr__(self, "orders", tuple(float(k) for k in np.atleast_1d(self.orders)))
        if self.excitation_rpm is not None and not (finite(self.excitation_rpm) and self.excitation_rpm > 0):
            raise OptionError(f"excitation_rpm must be a positive number, got {self.excitation_rpm!r}")

    @property
    def excitation_speed(self) -> float:
        """The rpm of the excitation table: ``excitation_rpm``, else ``idle_rpm``, else ``orders_rpm``'s start."""
        for rpm in (self.excitation_rpm, self.idle_rpm):
            if rpm is not None:
                return float(rpm)
        return self.orders_rpm[0]



@dataclass(frozen=True)
class Provenance:
    """The header's facts, so that a reader can reproduce the page."""

    version: str
    input_name: str
    input_sha256: str
    date: str
    command: str



def provenance(input_path, command: str, *, date: str | None = None) -> Provenance:
    """The :class:`Provenance` of a report of ``input_path`` made by ``command`` (now, UTC)."""
    from engsim.util.version import ENGSIM_VERSION as __version__
    p = Path(input_path)
    digest = hashlib.sha256(p.read_bytes()).hexdigest()
    when = date or _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")
    return Provenance(version=__version__, input_name=p.name, input_sha256=digest, date=when, command=command)



@dataclass(frozen=True)
class ReportResult:
    """What a report holds: ``sections`` (ids), ``verified`` (None without ``--verify``),
    ``video_bytes`` (the embedded videos' encoded size), ``bytes`` (the page)."""

    sections: tuple
    verified: bool | None
    video_bytes: int
    bytes: int
    path: Path | None = None
    includes: tuple = ()
