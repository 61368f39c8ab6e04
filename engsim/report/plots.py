"""Plots (matplotlib, headless Agg; PNG or SVG by the file extension), written atomically."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from engsim.analysis.frf import ISOLATION_RATIO, FrequencyResponse
from engsim.io._atomic import atomic_path
from engsim.model.system import DOF_NAMES
from engsim.analysis.solution import Solution

__all__ = ["plot_frf", "plot_mount_forces", "plot_ke_heatmap", "plot_frequency_map", "save"]

_FORMATS = (".png", ".svg")
_UNITS = ["m/N", "m/N", "m/N", "rad/N", "rad/N", "rad/N"]


def _figure(w=10, h=6):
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


def plot_frf(resp: FrequencyResponse, natural_hz, path, *, title: str = "") -> Path:
    """Magnitude (log) and phase of the C.G. response, natural frequencies marked."""
    is_torque = not np.any(resp.excitation.vector[:3])
    fig = _figure()
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    f = resp.frequencies_hz
    for i, name in enumerate(DOF_NAMES):
        unit = _UNITS[i].replace("/N", "/(N*m)") if is_torque else _UNITS[i]
        ax1.semilogy(f, np.abs(resp.cg[:, i]), label=f"{name} ({unit})")
        ax2.plot(f, np.degrees(np.angle(resp.cg[:, i])), lw=1)
    ax1.set_ylabel("C.G. displacement per unit excitation")
    ax2.set_ylabel("phase (deg)")
    ax2.set_xlabel("frequency (Hz)")
    ax2.set_ylim(-180, 180)
    ax2.set_yticks([-180, -90, 0, 90, 180])
    for ax in (ax1, ax2):
        _mark_modes(ax, natural_hz, f[-1])
        ax.grid(True, which="both", alpha=0.3)
    ax1.legend(fontsize=8, ncol=3)
    ax1.set_title(title or f"Frequency response: {resp.excitation.label}")
    return save(fig, path)


def plot_mount_forces(resp: FrequencyResponse, mount_names, natural_hz, path, *, title: str = "") -> Path:
    """Magnitude of the force each mount transmits to the ground (X, Y, Z and resultant)."""
    n = len(mount_names)
    fig = _figure(10, 2.2 * n + 1)
    axes = np.atleast_1d(fig.subplots(n, 1, sharex=True))
    f = resp.frequencies_hz
    unit = "N/(N*m)" if not np.any(resp.excitation.vector[:3]) else "N/N"
    for ax, name, forces in zip(axes, mount_names, np.moveaxis(resp.mount_forces, 1, 0)):
        for j, comp in enumerate("XYZ"):
            ax.semilogy(f, np.abs(forces[:, j]), lw=1, label=f"F{comp}")
        ax.semilogy(f, np.linalg.norm(np.abs(forces), axis=1), "k", lw=1.5, label="resultant")
        ax.set_ylabel(f"{name}\n({unit})")
        _mark_modes(ax, natural_hz, f[-1])
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8, ncol=4)
    axes[0].set_title(title or f"Force transmitted to the ground: {resp.excitation.label}")
    axes[-1].set_xlabel("frequency (Hz)")
    return save(fig, path)


def plot_ke_heatmap(sol: Solution, path, *, title: str = "") -> Path:
    """Kinetic-energy distribution (modes x DOF, percent), dominant DOF outlined."""
    from matplotlib.patches import Rectangle
    ke = sol.kinetic_energy_percent
    fig = _figure(8, 5)
    ax = fig.subplots()
    im = ax.imshow(ke, cmap="Blues", vmin=0, vmax=100)
    for i in range(6):
        j = int(np.argmax(ke[i]))
        ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, ec="crimson", lw=2))
        for jj in range(6):
            ax.text(jj, i, f"{ke[i, jj]:.0f}", ha="center", va="center", fontsize=9,
                    color="white" if ke[i, jj] > 60 else "black")
    ax.set_xticks(range(6), DOF_NAMES)
    ax.set_yticks(range(6), [f"mode {i + 1}\n{f:.2f} Hz" for i, f in enumerate(sol.frequencies_hz)])
    ax.set_title(title or "Kinetic energy distribution (% of each mode's kinetic energy)")
    fig.colorbar(im, ax=ax, label="percent")
    return save(fig, path)


def plot_frequency_map(sol: Solution, path, *, firing_hz: float | None = None, band=None, title: str = "") -> Path:
    """The six natural frequencies (labelled with their dominant DOF) against the
    excitation band: firing frequency and its sqrt(2) isolation limit."""
    fig = _figure(10, 3.8)
    ax = fig.subplots()
    f = sol.frequencies_hz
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
        ax.text(fi, 1.02 + 0.12 * (i % 2), f"{i + 1}: {fi:.2f} Hz\n{dof} {pct:.0f}%", ha="center", va="bottom",
                fontsize=8)
    ax.set_xlim(0, top)
    ax.set_ylim(0, 1.6)
    ax.set_yticks([])
    ax.set_xlabel("frequency (Hz)")
    if firing_hz or band:
        ax.legend(fontsize=8, loc="upper right")
    ax.set_title(title or "Natural frequencies and the excitation band")
    return save(fig, path)
