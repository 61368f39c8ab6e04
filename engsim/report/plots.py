"""Plots (matplotlib, headless Agg; PNG or SVG by the file extension), written atomically.

Any number of bodies: the FRF of a chosen body, the forces of every mount and
their sum into the ground, the kinetic-energy table over all 6n DOF (or per
body), all 6n natural frequencies, and the acceleration of one point under several inputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from engsim.analysis.frf import ISOLATION_RATIO, FrequencyResponse
from engsim.io.atomic import atomic_path
from engsim.model.system import DOF_NAMES, dof_names
from engsim.analysis.solution import Solution

__all__ = ["plot_frf", "plot_mount_forces", "plot_point_acceleration", "plot_ke_heatmap", "plot_frequency_map",
           "figure", "save"]

_FORMATS = (".png", ".svg")
_UNITS = ["m/N", "m/N", "m/N", "rad/N", "rad/N", "rad/N"]


def figure(w=10, h=6):
    """A headless matplotlib figure of ``w`` x ``h`` inches (Agg canvas, 100 dpi, constrained layout): the
    one figure of every engsim plot, so that each is drawn and saved the same way."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(w, h), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save(fig, path) -> Path:
    """Save as PNG or SVG (from the extension), atomically."""
    path = Path(path)
    if path.suffix.lower() not in _FORMATS:
        from engsim.errors import OptionError
        raise OptionError(f"plot file {path.name!r}: use a .png or .svg extension")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix[1:].lower(), dpi=100)
    return path


def _mark_modes(ax, natural_hz, fmax):
    for i, f in enumerate(natural_hz):
        if f <= fmax:
            ax.axvline(f, color="0.6", lw=0.8, ls="--")
            ax.text(f, 1.0, f" {i + 1}", transform=ax.get_xaxis_transform(), va="top", fontsize=8, color="0.4")


def _dof_units(is_torque, units="SI"):
    return [(u.replace("m/", "mm/", 1) if units == "mm" and u.startswith("m/") else u).replace("/N", "/(N*m)")
            if is_torque else (u.replace("m/", "mm/", 1) if units == "mm" and u.startswith("m/") else u)
            for u in _UNITS]


def _is_torque(resp):
    return not resp.is_base_input and not np.any(resp.excitation.wrench[:3])


def _base_units(units="SI"):
    """Base inputs: the C.G. units per m (per mm with ``units="mm"``) of base motion."""
    per = "mm" if units == "mm" else "m"
    return [f"{per}/{per}"] * 3 + [f"rad/{per}"] * 3


def plot_frf(resp: FrequencyResponse, natural_hz, path, *, title: str = "", body=0, units: str = "SI") -> Path:
    """Magnitude (log) and phase of one body's C.G. response (``body``: name or index, default
    the engine), natural frequencies marked; ``units="mm"``: translations in mm."""
    from engsim.report import units as un
    x = resp.body_displacement(body)
    x = un.scale_dof_vector(x.real, units) + 1j * un.scale_dof_vector(x.imag, units)
    if resp.is_base_input:  # per mm of base motion with units="mm"
        x = x / un.factor(units, "length")
    name = body if isinstance(body, str) else resp.body_names[int(body)]
    fig = figure()
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    f = resp.frequencies_hz
    dof_units = _base_units(units) if resp.is_base_input else _dof_units(_is_torque(resp), units)
    for i, (dof, unit) in enumerate(zip(DOF_NAMES, dof_units)):
        ax1.semilogy(f, np.abs(x[:, i]), label=f"{dof} ({unit})")
        ax2.plot(f, np.degrees(np.angle(x[:, i])), lw=1)
    ax1.set_ylabel("C.G. displacement per unit excitation" if resp.n_bodies == 1
                   else f"{name} C.G. displacement per unit excitation")
    ax2.set_ylabel("phase (deg)")
    ax2.set_xlabel("frequency (Hz)")
    ax2.set_ylim(-180, 180)
    ax2.set_yticks([-180, -90, 0, 90, 180])
    for ax in (ax1, ax2):
        _mark_modes(ax, natural_hz, f[-1])
        ax.grid(True, which="both", alpha=0.3)
    ax1.legend(fontsize=8, ncol=3)
    what = "" if resp.n_bodies == 1 else f" ({name})"
    ax1.set_title(title or f"Frequency response{what}: {resp.excitation.label}")
    return save(fig, path)


def plot_mount_forces(resp: FrequencyResponse, mount_names, natural_hz, path, *, title: str = "",
                      units: str = "SI") -> Path:
    """Magnitude of the force each mount transmits to its base side (X, Y, Z and resultant),
    every mount, and in a last panel the sum into the ground.  ``mount_names``: None for the
    names in ``resp``.  ``units="mm"``: base inputs per mm of base motion (loads: no change)."""
    names = list(mount_names if mount_names is not None else resp.mount_names)
    bases = list(resp.mount_bases) or ["ground"] * len(names)
    n = len(names) + 1
    fig = figure(10, (2.2 if n <= 7 else 1.5) * n + 1)
    axes = np.atleast_1d(fig.subplots(n, 1, sharex=True))
    f = resp.frequencies_hz
    unit = "N/(N*m)" if _is_torque(resp) else "N/N"
    per = 1.0
    if resp.is_base_input:
        unit, per = ("N/mm", 1e-3) if units == "mm" else ("N/m", 1.0)
    series = [per * s for s in list(np.moveaxis(resp.mount_forces, 1, 0)) + [resp.ground_force]]
    labels = [nm if resp.n_bodies == 1 else f"{nm} on {b}" for nm, b in zip(names, bases)] + ["into ground"]
    for ax, name, forces in zip(axes, labels, series):
        for j, comp in enumerate("XYZ"):
            ax.semilogy(f, np.abs(forces[:, j]), lw=1, label=f"F{comp}")
        ax.semilogy(f, np.linalg.norm(np.abs(forces), axis=1), "k", lw=1.5, label="resultant")
        ax.set_ylabel(f"{name}\n({unit})", fontsize=9 if n <= 7 else 7)
        _mark_modes(ax, natural_hz, f[-1])
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8, ncol=4)
    what = "the ground" if resp.n_bodies == 1 else "each mount's base (last: the sum into the ground)"
    axes[0].set_title(title or f"Force transmitted to {what}: {resp.excitation.label}")
    axes[-1].set_xlabel("frequency (Hz)")
    return save(fig, path)


def plot_point_acceleration(runs, point, natural_hz, path, *, title: str = "", units: str = "SI") -> Path:
    """Magnitude of a point's acceleration (X, Y, Z and resultant) against frequency, one panel per run.

    ``runs``: (label, :class:`FrequencyResponse`) pairs; ``point``: the point label (a ``[[points]]`` name or a
    ``--point``) of every panel, or a sequence of one per run (``engsim frf --plots``: one run, a panel per
    point).  Each panel per unit input of its run: m/s^2 per N*m of a torque, per N of a force, per m of base
    motion (``units="mm"``: mm/s^2 per mm of base motion; loads: m/s^2 either way).  ``natural_hz``: the
    natural frequencies to mark."""
    from engsim.errors import OptionError
    runs = list(runs)
    if not runs:
        raise OptionError("plot_point_acceleration: give at least one (label, response) run")
    names = [point] * len(runs) if isinstance(point, str) else list(point)
    if len(names) != len(runs):
        raise OptionError(f"plot_point_acceleration: {len(names)} point names for {len(runs)} runs")
    fig = figure(10, 2.6 * len(runs) + 1)
    axes = np.atleast_1d(fig.subplots(len(runs), 1, sharex=True))
    for ax, (label, resp), point in zip(axes, runs, names):
        if point not in resp.point_labels:
            raise OptionError(f"plot_point_acceleration: run {label!r} has no point {point!r}; its points: "
                              f"{', '.join(resp.point_labels) or 'none'}")
        i = list(resp.point_labels).index(point)
        acc = -(resp.omega ** 2)[:, None] * resp.points[:, i, :]  # (nf, 3) m/s^2 per unit input
        if resp.is_base_input:  # per m of base motion: the same number per mm of both (mm/s^2 per mm)
            unit = "(m/s^2)/m" if units != "mm" else "(mm/s^2)/mm"
        else:
            unit = "(m/s^2)/(N*m)" if _is_torque(resp) else "(m/s^2)/N"
        f = resp.frequencies_hz
        for j, comp in enumerate("XYZ"):
            ax.semilogy(f, np.abs(acc[:, j]), lw=1, label=f"a{comp}")
        ax.semilogy(f, np.linalg.norm(np.abs(acc), axis=1), "k", lw=1.5, label="resultant")
        ax.set_ylabel(f"{label}\n{unit}", fontsize=9)
        ax.set_title(f"{point}: {resp.excitation.label}", fontsize=8)
        _mark_modes(ax, natural_hz, f[-1])
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8, ncol=4, loc="lower right")
    if title:
        fig.suptitle(title)
    axes[-1].set_xlabel("frequency (Hz)")
    return save(fig, path)


def plot_ke_heatmap(sol: Solution, path, *, title: str = "", by_body: bool = False) -> Path:
    """Kinetic-energy distribution (modes x DOF, percent; 6n x 6n for n bodies, the free DOF's with held ones), dominant
    DOF outlined; ``by_body``: modes x bodies (each body's share of each mode)."""
    from matplotlib.patches import Rectangle
    system = sol.system
    ke = sol.body_kinetic_energy_percent if by_body else sol.kinetic_energy_percent
    nm, nc = ke.shape
    cols = list(system.body_names if by_body else dof_names(system.body_names, bare_single_body=True))
    if not by_body and system.is_reduced:  # the free DOF only (the KE table's columns)
        cols = [cols[i] for i in system.free_index]
    fig = figure(max(8.0, 0.75 * nc + 3) if not by_body else 4 + 1.2 * nc, max(5.0, 0.45 * nm + 1.5))
    ax = fig.subplots()
    im = ax.imshow(ke, cmap="Blues", vmin=0, vmax=100, aspect="auto")
    size = 9 if nc <= 6 else 7
    for i in range(nm):
        j = int(np.argmax(ke[i]))
        ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, ec="crimson", lw=2))
        for jj in range(nc):
            ax.text(jj, i, f"{ke[i, jj]:.0f}", ha="center", va="center", fontsize=size,
                    color="white" if ke[i, jj] > 60 else "black")
    if not by_body:  # a line between the bodies' columns
        first = np.searchsorted(system.free_index, 6 * np.arange(1, system.n_bodies)) if system.is_reduced \
            else 6 * np.arange(1, system.n_bodies)
        for j in first:
            ax.axvline(j - 0.5, color="0.2", lw=1.5)
    ax.set_xticks(range(nc), cols, rotation=0 if nc <= 6 else 60, ha="center" if nc <= 6 else "right", fontsize=size)
    ax.set_yticks(range(nm), [f"mode {i + 1}\n{f:.2f} Hz" for i, f in enumerate(sol.frequencies_hz)],
                  fontsize=size)
    what = "each body's share" if by_body else "% of each mode's kinetic energy"
    ax.set_title(title or f"Kinetic energy distribution ({what})")
    fig.colorbar(im, ax=ax, label="percent")
    return save(fig, path)


def plot_frequency_map(sol: Solution, path, *, firing_hz: float | None = None, band=None, title: str = "") -> Path:
    """Every natural frequency (6n; labelled with its dominant DOF) against the
    excitation band: firing frequency and its sqrt(2) isolation limit."""
    f = sol.frequencies_hz
    levels = 2 if len(f) <= 6 else 4
    fig = figure(10 if len(f) <= 6 else 14, 3.8 if levels == 2 else 5.0)
    ax = fig.subplots()
    top = max(f.max(), firing_hz or 0, (band or (0, 0))[1]) * 1.15
    if firing_hz:
        limit = firing_hz / ISOLATION_RATIO
        ax.axvspan(0, limit, color="tab:green", alpha=0.12, label="modes here are isolated (f_n < f_firing / sqrt(2))")
        ax.axvspan(limit, top, color="tab:red", alpha=0.07, label="modes here amplify the firing excitation")
        ax.axvline(firing_hz, color="tab:red", lw=2, label=f"idle firing {firing_hz:.1f} Hz")
        ax.axvline(limit, color="tab:green", lw=1.5, ls="--", label=f"f_firing / sqrt(2) = {limit:.1f} Hz")
    if band:
        ax.axvspan(band[0], band[1], color="tab:orange", alpha=0.15, label=f"band {band[0]:g}-{band[1]:g} Hz")
    for i, (fi, (dof, pct)) in enumerate(zip(f, sol.dominant_dof)):
        ax.plot([fi, fi], [0, 1], color="tab:blue", lw=2)
        ax.text(fi, 1.02 + 0.12 * (i % levels), f"{i + 1}: {fi:.2f} Hz\n{dof} {pct:.0f}%", ha="center",
                va="bottom", fontsize=8 if levels == 2 else 7)
    ax.set_xlim(0, top)
    ax.set_ylim(0, 1.6 if levels == 2 else 1.9)
    ax.set_yticks([])
    ax.set_xlabel("frequency (Hz)")
    if firing_hz or band:
        ax.legend(fontsize=8, loc="upper right")
    ax.set_title(title or "Natural frequencies and the excitation band")
    return save(fig, path)
