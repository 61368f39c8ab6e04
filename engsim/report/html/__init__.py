"""The design report: one self-contained HTML page per design (``engsim report``),
and an index page over a batch (``engsim batch --report``).

The page opens from disk in any current browser with no network access: plain
HTML and CSS, every picture inline (SVG plots from :mod:`engsim.report.plots`,
the axes picture as a PNG data URI, mode videos as base64 MP4 and optionally
WebM/VP9), and a few lines of script that sort a table when its header is
clicked.  No framework, no CDN, no external request of any kind.  Tables are
real HTML tables (they paste into a spreadsheet as cells), each number with its
unit in the column header.

This package only formats: :func:`engsim.workflows.report.build_report` computes a design's results
(the solution, damped modes, forced responses, the MuJoCo verification, the axes picture and the videos)
into a :class:`~engsim.report.html.results.DesignResults` and hands it to
:func:`~engsim.report.html.design.render_report`.  Nothing here imports MuJoCo, the simulation or the renderer.

- :mod:`engsim.report.html.page` -- markup, style sheet, script, escaping, tables, inline SVG plots
- :mod:`engsim.report.html.options` -- :class:`ReportOptions`, :class:`Provenance` / :func:`provenance`,
  :class:`ReportResult`
- :mod:`engsim.report.html.results` -- the computed results a page formats (:class:`DesignResults`)
- :mod:`engsim.report.html.inputs` -- sections: bodies, mounts, mount damping, the matrices
- :mod:`engsim.report.html.modes` -- sections: frequencies and modes, frequency-dependent mounts, kinetic
  energy, the elastic and torque roll axes
- :mod:`engsim.report.html.statics` -- section: static deflection and mount forces
- :mod:`engsim.report.html.response` -- sections: forced response and transmitted forces, idle shake
- :mod:`engsim.report.html.orders` -- sections of a crank train: engine excitation, Campbell diagram, mount
  forces by order
- :mod:`engsim.report.html.checks` -- sections: the MuJoCo verification, a design file's targets
- :mod:`engsim.report.html.videos` -- section: the mode videos
- :mod:`engsim.report.html.includes` -- the included JSON files: :class:`Include`, :func:`read_include`,
  :func:`include_kind`, :data:`INCLUDE_KINDS`, their tables and plots
- :mod:`engsim.report.html.design` -- :func:`render_report`: the sections in order under the header
- :mod:`engsim.report.html.batch_index` -- :func:`build_batch_index` / :func:`write_batch_index`,
  :func:`ranked_keys`, the batch's index page

``engsim.report.html.build_report`` and ``engsim.report.html.write_report`` (compute, then render; write
atomically) are deprecated aliases of :func:`engsim.workflows.report.build_report` and
:func:`engsim.workflows.report.write_report`, kept for one release: the one import of this package from a
higher layer, made only when one of the two names is asked for.
"""

from __future__ import annotations

from engsim.report.html.batch_index import (DEFAULT_SORT, INDEX_TAIL_ROWS, MAX_INDEX_ROWS, VISIBLE_INDEX_ROWS,
                                            BatchIndexResult, build_batch_index, ranked_keys, write_batch_index)
from engsim.report.html.design import render_report
from engsim.report.html.includes import INCLUDE_KINDS, Include, include_kind, read_include
from engsim.report.html.options import Provenance, ReportOptions, ReportResult, provenance
from engsim.report.html.page import CSS, FREQUENCY_DECIMALS, SORT_JS
from engsim.report.html.results import DesignResults

__all__ = ["ReportOptions", "Provenance", "provenance", "ReportResult", "Include", "read_include", "include_kind",
           "INCLUDE_KINDS", "render_report", "DesignResults", "build_batch_index", "write_batch_index",
           "BatchIndexResult", "ranked_keys", "DEFAULT_SORT", "CSS", "SORT_JS", "FREQUENCY_DECIMALS", "MAX_INDEX_ROWS",
           "INDEX_TAIL_ROWS", "VISIBLE_INDEX_ROWS"]

#: The computing functions that moved to :mod:`engsim.workflows.report`, still found here for one release.
_MOVED = ("build_report", "write_report")


def __getattr__(name):
    """``build_report`` / ``write_report``: the functions of :mod:`engsim.workflows.report`, with a
    :class:`DeprecationWarning` that names their new home (a lazy import: the report package does not
    import the workflows at import)."""
    if name in _MOVED:
        import warnings

        from engsim.workflows import report as workflow
        warnings.warn(f"engsim.report.html.{name} is deprecated and will be removed in the next release; use "
                      f"engsim.workflows.report.{name} (the report package only formats results)",
                      DeprecationWarning, stacklevel=2)
        return getattr(workflow, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
