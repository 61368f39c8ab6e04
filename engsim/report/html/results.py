"""Every number and picture of one design report, computed before the page is written.

:func:`engsim.workflows.report.build_report` computes them (the analysis, the MuJoCo verification, the
renderer's picture and videos) into a :class:`DesignResults`; :func:`engsim.report.html.design.render_report`
only formats it.  A section that needs a number finds it here: the page computes nothing of its own.

- :class:`DesignResults` -- the whole report's results
- :class:`DynamicMounts` / :class:`DynamicAxisPeak` -- the frequency-dependent mount axes and their
  effective natural frequencies
- :class:`DesignTargets` -- a design file's targets evaluated at this design
- :class:`ModeVideo` -- one mode's encoded videos
"""

from __future__ import annotations

from dataclasses import dataclass

from engsim.report.html.options import ReportOptions

__all__ = ["DesignResults", "DynamicMounts", "DynamicAxisPeak", "DesignTargets", "ModeVideo"]


@dataclass(frozen=True)
class DynamicAxisPeak:
    """One mount axis with a frequency-dependent model and its loss-angle peak.

    Attributes
    ----------
    axis : engsim.analysis.dynamic_stiffness.DynamicAxis -- the axis (``label``, ``model``)
    peak_hz : float or None -- the loss-angle peak in 0.1-200 Hz (None for a table: no closed form)
    peak_loss_deg : float or None -- the loss angle there
    """

    axis: object
    peak_hz: float | None
    peak_loss_deg: float | None


@dataclass(frozen=True)
class DynamicMounts:
    """The design's frequency-dependent mounts: ``axes`` (a :class:`DynamicAxisPeak` per axis, mount order)
    and ``effective`` (:class:`engsim.analysis.dynamic_stiffness.EffectiveFrequencies`)."""

    axes: tuple
    effective: object


@dataclass(frozen=True)
class DesignTargets:
    """A design file's ``spec`` (:class:`engsim.studies.optimize.DesignSpec`) and its ``evaluation`` at this
    design (:func:`engsim.studies.optimize.evaluate`)."""

    spec: object
    evaluation: object


@dataclass(frozen=True)
class ModeVideo:
    """One mode's videos: ``mode`` (1-based) and ``sources`` ((MIME type, bytes), MP4 first, WebM after)."""

    mode: int
    sources: tuple

    @property
    def size(self) -> int:
        """Bytes of every source together (before base64)."""
        return sum(len(b) for _, b in self.sources)


@dataclass(frozen=True)
class DesignResults:
    """What a design report shows, all of it computed.

    Attributes
    ----------
    given : EngineSystem -- the design as given (the input tables, the verification)
    system : EngineSystem -- the system the page describes: ``given``, or its tangent at the operating point
    solution : engsim.analysis.solution.Solution -- modes, axes, statics of ``system``
    options : ReportOptions -- what the page holds
    static_ratios : (n_mounts,) float -- each mount's dynamic / static stiffness ratio of the static tables
    operating_point : engsim.analysis.operating_point.OperatingPoint or None -- with ``options.case``
    damped_modes : engsim.analysis.frf.DampedModes or None -- None with frequency-dependent mounts
    dynamic : DynamicMounts or None -- only with frequency-dependent mounts
    responses : tuple of engsim.analysis.frf.FrequencyResponse -- one per ``options.excitations``
    idle : engsim.analysis.frf.IdleShake or None -- with ``options.idle_rpm``
    design : DesignTargets or None -- with ``options.design``
    verification : dict or None -- the MuJoCo cross-validation (``engsim verify --json``'s dict)
    verified : bool or None -- whether it passed (None: not run)
    picture_png : bytes or None -- the axes picture
    videos : tuple of ModeVideo or None -- with ``options.videos``
    participation : engsim.analysis.participation.UnitLoadParticipation or None -- the modes' shares of the
        six unit loads at the engine's C.G. (the Modes section's table)
    excitation : engsim.analysis.excitation.Excitation or None -- with a crank train: its load by order at
        ``options.excitation_speed``
    orders : engsim.analysis.orders.OrderResponse or None -- with a crank train: the response by order over
        ``options.orders_rpm`` (the Campbell diagram, the mount forces by order)
    """

    given: object
    system: object
    solution: object
    options: ReportOptions
    static_ratios: object
    operating_point: object = None
    damped_modes: object = None
    dynamic: DynamicMounts | None = None
    responses: tuple = ()
    idle: object = None
    design: DesignTargets | None = None
    verification: dict | None = None
    verified: bool | None = None
    picture_png: bytes | None = None
    videos: tuple | None = None
    participation: object = None
    excitation: object = None
    orders: object = None
