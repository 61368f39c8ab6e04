"""Reports of the steady response by engine order over rpm (``engsim orders``): JSON, text, CSV and plots of
an :class:`~engsim.analysis.orders.OrderResponse` (SI: N, m, rad, Hz; phases in degrees, relative to crank
angle 0).

JSON keys: ``rpm``, ``orders``, ``mount_forces`` (each mount's force on its base side in its local axes
P, Q, R, per order: ``magnitude`` and ``phase_deg`` ``[n_rpm][3]``), ``mount_forces_global`` (the same in the
reference axes, as ``engsim frf`` reports mount forces), ``cg_displacement`` (the engine's C.G., per order,
``[n_rpm][6]``; every body's under ``bodies``), ``natural_frequencies_hz`` (``[n_rpm][6n]``, ascending: they vary
with rpm when spinning inertia couples the rotations, ``gyroscopic``), ``crossings`` (the Campbell diagram's
``mode``, ``order``, ``rpm``, ``frequency_hz``), ``peak_mount_force`` (each mount's largest force over a
cycle, per order: its maximum over the sweep and where), and ``modal_participation`` (each undamped mode's
modal force and share of the response, per order, ``[n_rpm][nf]``).  Where a mount has rotational rates or
damping, also ``mount_moments`` and ``mount_moments_global`` (N*m, as the forces) and ``peak_mount_moment``;
the keys of other files are as before.  With bodies of fewer than six DOF, ``dof_names``, the natural
frequencies and the modal participation are the free DOF's (nf of them); the C.G. displacements stay six per
body, the held entries 0 (as ``engsim frf`` writes them).
"""

from __future__ import annotations

import numpy as np

from engsim.analysis.orders import ModalParticipation, OrderResponse
from engsim.model.system import AXIS_NAMES

__all__ = ["to_dict", "participation_to_dict", "format_text", "to_csv", "plot_mount_forces", "plot_campbell",
           "plot_waterfall",
           "write_plots"]

_CSV_DOF = ("x", "y", "z", "rx", "ry", "rz")
_LOCAL = ("p", "q", "r")
#: Orders side by side in the text report's table (then a further table): 6 keep it within ~120 columns.
_ORDERS_PER_TABLE = 6


def _magphase(a) -> dict:
    a = np.asarray(a)
    return {"magnitude": np.abs(a).tolist(), "phase_deg": np.degrees(np.angle(a)).tolist()}


def _per_order(resp: OrderResponse, forces) -> list:
    return [{"mount": name, "order": float(k), **_magphase(forces[:, j, n])}
            for n, name in enumerate(resp.mount_names) for j, k in enumerate(resp.orders)]


def _peaks(resp: OrderResponse, peak=None, key: str = "force_n") -> list:
    peak = resp.peak_mount_force() if peak is None else peak
    out = []
    for n, name in enumerate(resp.mount_names):
        for j, k in enumerate(resp.orders):
            i = int(np.argmax(peak[:, j, n]))
            out.append({"mount": name, "order": float(k), key: float(peak[i, j, n]),
                        "rpm": float(resp.rpm[i])})
    return out


def _moments(resp: OrderResponse) -> dict:
    """``mount_moments``, ``mount_moments_global`` and ``peak_mount_moment`` where a mount has rotational rates
    or damping; nothing otherwise (the keys of other files as before)."""
    if resp.mount_moments is None:
        return {}
    return {"mount_moments": _per_order(resp, resp.mount_moments),
            "mount_moments_global": _per_order(resp, resp.mount_moments_global),
            "peak_mount_moment": _peaks(resp, resp.peak_mount_moment(), "moment_nm")}


def participation_to_dict(mp: ModalParticipation, orders) -> dict:
    """JSON-ready dict of a :class:`~engsim.analysis.orders.ModalParticipation`."""
    return {"natural_frequencies_hz": mp.natural_frequencies_hz.tolist(),
            "modal_force": [{"order": float(k), **_magphase(mp.modal_force[:, j])} for j, k in enumerate(orders)],
            "share_percent": [{"order": float(k), "values": mp.share_percent[:, j].tolist()}
                              for j, k in enumerate(orders)]}


def to_dict(resp: OrderResponse, *, case: str | None = None, participation: ModalParticipation | None = None) -> dict:
    """JSON-ready dict of an order response (the module docstring's keys; ``modal_participation`` with
    ``participation``)."""
    bodies = []
    for b, name in enumerate(resp.body_names):
        x = resp.cg[..., 6 * b:6 * b + 6]
        bodies.append({"name": name, "cg_displacement": [{"order": float(k), **_magphase(x[:, j])}
                                                          for j, k in enumerate(resp.orders)]})
    return {"rpm": resp.rpm.tolist(), "orders": resp.orders.tolist(), "case": case, "damping": resp.damping,
            "gyroscopic": resp.gyroscopic, "rotating_inertia": resp.rotating_inertia,
            "spin_axis": resp.spin_axis.tolist(), "spin_body": resp.spin_body,
            "mounts": list(resp.mount_names), "mount_axes": list(AXIS_NAMES),
            "mount_forces": _per_order(resp, resp.mount_forces),
            "mount_forces_global": _per_order(resp, resp.mount_forces_global),
            "cg_displacement": bodies[0]["cg_displacement"], "bodies": bodies,
            "dof_names": list(resp.dof_names),
            "natural_frequencies_hz": resp.natural_frequencies_hz.tolist(),
            "crossings": [{"mode": c.mode, "order": c.order, "rpm": c.rpm, "frequency_hz": c.frequency_hz}
                          for c in resp.crossings],
            "peak_mount_force": _peaks(resp),
            **_moments(resp),
            **({} if participation is None else
               {"modal_participation": participation_to_dict(participation, resp.orders)})}


def _order_label(k: float) -> str:
    return f"{k:g}"


def _format_participation(resp: OrderResponse, mp: ModalParticipation) -> list:
    """Per order, at the rpm of its largest response (mass-weighted), the modes with the largest shares."""
    o = ["", " MODAL PARTICIPATION (at each order's largest response: the modes' shares of it, percent)"]
    size = np.sqrt(np.einsum("roj->ro", np.abs(mp.modal_response) ** 2))
    for j, k in enumerate(resp.orders):
        i = int(np.argmax(size[:, j]))
        if size[i, j] <= 1e-9 * float(size.max()):  # round-off of an order the crank train does not excite
            o.append(f"   order {_order_label(k):<5} not excited")
            continue
        top = np.argsort(-mp.share_percent[i, j])[:3]
        cells = ", ".join(f"mode {m + 1} {mp.share_percent[i, j, m]:.1f}" for m in top)
        o.append(f"   order {_order_label(k):<5} at {resp.rpm[i]:7.0f} rpm: {cells}")
    return o


def _format_moments(resp: OrderResponse, w: int) -> list:
    """The peak moment of each mount with rotational rates, per order and where (the orders in one line each)."""
    peak = resp.peak_mount_moment()
    rotational = [n for n in range(len(resp.mount_names)) if np.any(peak[..., n] > 0)]
    return (["", " PEAK MOUNT MOMENT PER ORDER (N*m, from the rotational rates, the largest over a cycle, at rpm)"]
            + _peak_table(resp, peak, rotational, w))


def _peak_table(resp: OrderResponse, peak, mounts, w: int) -> list:
    """The lines of a table of ``peak`` (nr, no, m) of the ``mounts`` (indices) per order, each cell the largest
    over the sweep and its rpm ("0" below 1e-9 of the largest: round-off of an order not excited), the orders
    :data:`_ORDERS_PER_TABLE` to a block."""
    noise = 1e-9 * float(peak.max()) if peak.size else 0.0
    o = []
    for start in range(0, len(resp.orders), _ORDERS_PER_TABLE):
        block = range(start, min(start + _ORDERS_PER_TABLE, len(resp.orders)))
        o.append(f"   {'mount':{w}}" + "".join(f"{'order ' + _order_label(resp.orders[j]):>17}" for j in block))
        for n in mounts:
            cells = []
            for j in block:
                i = int(np.argmax(peak[:, j, n]))
                cells.append(f"{peak[i, j, n]:9.4g} @{resp.rpm[i]:6.0f}" if peak[i, j, n] > noise else "0")
            o.append(f"   {resp.mount_names[n]:{w}}" + "".join(f"{c:>17}" for c in cells))
        if start + _ORDERS_PER_TABLE < len(resp.orders):
            o.append("")
    return o


def format_text(resp: OrderResponse, *, case: str | None = None, participation: ModalParticipation | None = None
                ) -> str:
    """The ``engsim orders`` text report: each mount's peak force per order and where, the natural
    frequencies, the crossings (and the modal participation with ``participation``)."""
    r0, r1 = resp.rpm[0], resp.rpm[-1]
    o = [f"ORDER RESPONSE: {len(resp.rpm)} speeds {r0:g}..{r1:g} rpm, orders "
         + ", ".join(_order_label(k) for k in resp.orders) + f" (damping: {resp.damping})"]
    if case:
        o.append(f" AT THE OPERATING POINT OF LOAD CASE {case}")
    if resp.gyroscopic:
        o.append(f" GYROSCOPIC: {resp.rotating_inertia:g} kg*m^2 spinning with the crank about "
                 f"({', '.join(f'{v:.4g}' for v in resp.spin_axis)}) in {resp.spin_body}")
    w = max(8, max(len(n) for n in resp.mount_names) + 2)
    o += ["", " PEAK MOUNT FORCE PER ORDER (N, the largest over a cycle, at rpm; 0: the order is not excited)"]
    o += _peak_table(resp, resp.peak_mount_force(), range(len(resp.mount_names)), w)
    if resp.mount_moments is not None:
        o += _format_moments(resp, w)
    nat = resp.natural_frequencies_hz
    o += ["", " NATURAL FREQUENCIES (Hz)" + (f" at {r0:g} and {r1:g} rpm" if resp.gyroscopic else "")]
    for m in range(nat.shape[1]):
        o.append(f"   mode {m + 1:<3} {nat[0, m]:10.3f}" + (f" {nat[-1, m]:10.3f}" if resp.gyroscopic else ""))
    o += ["", f" CROSSINGS (an order line meets a natural frequency): {len(resp.crossings)}"]
    if resp.crossings:
        o.append(f"   {'mode':>6}{'order':>8}{'rpm':>10}{'Hz':>10}")
        for c in sorted(resp.crossings, key=lambda c: (c.rpm, c.mode)):
            o.append(f"   {c.mode:6d}{_order_label(c.order):>8}{c.rpm:10.1f}{c.frequency_hz:10.3f}")
    if participation is not None:
        o += _format_participation(resp, participation)
    return "\n".join(o) + "\n"


def to_csv(resp: OrderResponse) -> str:
    """One row per rpm and order: rpm, order, frequency, every mount's force on its base (local P, Q, R, then
    reference X, Y, Z; magnitude and phase) and every body's C.G. displacement (six per body, the held DOF of a
    body with ``dofs`` 0); where a mount has rotational rates, then every mount's moment (local P, Q, R, then
    reference X, Y, Z; N*m)."""
    cols = ["rpm", "order", "frequency_hz"]
    cols += [f"{n}_f{a}_{q}" for n in resp.mount_names for a in _LOCAL for q in ("mag", "phase_deg")]
    cols += [f"{n}_f{a}_{q}" for n in resp.mount_names for a in "xyz" for q in ("mag", "phase_deg")]
    cols += [f"{b}_{d}_{q}" for b in resp.body_names for d in _CSV_DOF for q in ("mag", "phase_deg")]
    nr, no = len(resp.rpm), len(resp.orders)
    parts = [resp.mount_forces.reshape(nr, no, -1), resp.mount_forces_global.reshape(nr, no, -1), resp.cg]
    if resp.mount_moments is not None:
        cols += [f"{n}_m{a}_{q}" for n in resp.mount_names for a in _LOCAL for q in ("mag", "phase_deg")]
        cols += [f"{n}_m{a}_{q}" for n in resp.mount_names for a in "xyz" for q in ("mag", "phase_deg")]
        parts += [resp.mount_moments.reshape(nr, no, -1), resp.mount_moments_global.reshape(nr, no, -1)]
    z = np.concatenate(parts, axis=-1).reshape(nr * no, -1)
    table = np.empty((nr * no, 3 + 2 * z.shape[1]))
    table[:, 0] = np.repeat(resp.rpm, no)
    table[:, 1] = np.tile(resp.orders, nr)
    table[:, 2] = resp.frequencies_hz.reshape(-1)
    table[:, 3::2] = np.abs(z)
    table[:, 4::2] = np.degrees(np.angle(z))
    rows = [",".join(cols)] + [",".join(repr(float(v)) for v in row) for row in table]
    return "\n".join(rows) + "\n"


def _colors(n: int) -> list:
    """A colour per order: tab10's, then turbo's (without its darkest and palest ends) for more than 10."""
    from matplotlib import colormaps
    if n <= 10:
        return [colormaps["tab10"](i) for i in range(n)]
    return [colormaps["turbo"](0.05 + 0.85 * i / (n - 1)) for i in range(n)]


def _excited(peak) -> np.ndarray:
    """(no,) bool: the orders whose force rises above round-off somewhere (1e-9 of the largest)."""
    return peak.max(axis=(0, 2)) > 1e-9 * float(peak.max())


def plot_mount_forces(resp: OrderResponse, path, *, title: str = ""):
    """Each mount's peak force per order against rpm, a panel per mount (log scale)."""
    from engsim.report.plots import figure, save
    peak = resp.peak_mount_force()
    n = len(resp.mount_names)
    fig = figure(10, (2.2 if n <= 7 else 1.5) * n + 1)
    axes = np.atleast_1d(fig.subplots(n, 1, sharex=True))
    floor = max(float(peak.max()) * 1e-6, 1e-300)  # six decades below the largest force
    colors, excited = _colors(len(resp.orders)), _excited(peak)
    for ax, name, p in zip(axes, resp.mount_names, np.moveaxis(peak, 2, 0)):
        for j in np.flatnonzero(excited):
            ax.semilogy(resp.rpm, np.maximum(p[:, j], floor), lw=1.2, color=colors[j],
                        label=f"order {_order_label(resp.orders[j])}")
        ax.set_ylim(bottom=floor)
        ax.set_ylabel(f"{name}\n(N)", fontsize=9 if n <= 7 else 7)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8, ncol=min(len(resp.orders), 6))
    quiet = [_order_label(k) for k, e in zip(resp.orders, excited) if not e]
    axes[0].set_title(title or "Peak force each mount passes to its base, per engine order"
                      + (f" (not excited: {', '.join(quiet)})" if quiet else ""))
    axes[-1].set_xlabel("engine speed (rpm)")
    return save(fig, path)


def plot_campbell(resp: OrderResponse, path, *, title: str = ""):
    """The Campbell diagram: natural frequencies against rpm, the order lines, the crossings marked (filled
    where the order excites a mount force above round-off)."""
    from engsim.report.plots import figure, save
    fig = figure(9, 6)
    ax = fig.subplots()
    nat = resp.natural_frequencies_hz
    for m in range(nat.shape[1]):
        ax.plot(resp.rpm, nat[:, m], "k", lw=1.3, label="natural frequencies" if m == 0 else None)
    top = 1.15 * float(nat.max())
    for k, color in zip(resp.orders, _colors(len(resp.orders))):
        ax.plot(resp.rpm, k * resp.rpm / 60, "--", lw=1.0, color=color)
        rpm = min(60 * 0.97 * top / k, resp.rpm[-1])  # the label where the line leaves the plot
        if rpm >= resp.rpm[0]:
            ax.annotate(_order_label(k), (rpm, k * rpm / 60), fontsize=8, color=color, xytext=(2, -10),
                        textcoords="offset points")
    excited = dict(zip(resp.orders.tolist(), _excited(resp.peak_mount_force()).tolist()))
    for on, style in ((True, dict(mfc="tab:red", mec="tab:red", label="crossings of an excited order")),
                      (False, dict(mfc="none", mec="0.5", label="crossings of an order not excited"))):
        marks = [c for c in resp.crossings if excited[c.order] == on]
        if marks:
            ax.plot([c.rpm for c in marks], [c.frequency_hz for c in marks], "o", ms=6, **style)
    ax.set_xlim(resp.rpm[0], resp.rpm[-1])
    ax.set_ylim(0, top)
    ax.set_xlabel("engine speed (rpm)")
    ax.set_ylabel("frequency (Hz)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower right", framealpha=0.9)
    ax.set_title(title or "Campbell diagram: natural frequencies and engine orders (dashed, labelled by order)")
    return save(fig, path)


def plot_waterfall(resp: OrderResponse, path, *, title: str = ""):
    """A waterfall of the largest mount force: each order's peak force against its frequency, at each rpm
    (a trace per rpm, stems at the orders), for the mount with the largest force of the sweep."""
    from engsim.report.plots import figure, save
    peak = resp.peak_mount_force()
    n = int(np.argmax(peak.max(axis=(0, 1))))
    fig = figure(10, 7)
    ax = fig.add_subplot(projection="3d")
    step = max(1, len(resp.rpm) // 40)
    for i in range(0, len(resp.rpm), step):
        f, p = resp.frequencies_hz[i], peak[i, :, n]
        for fk, pk in zip(f, p):
            ax.plot([fk, fk], [resp.rpm[i]] * 2, [0, pk], color="0.6", lw=0.6)
    colors = _colors(len(resp.orders))
    for j in np.flatnonzero(_excited(peak)):
        k, color = resp.orders[j], colors[j]
        ax.plot(resp.frequencies_hz[:, j], resp.rpm, peak[:, j, n], lw=1.2, color=color,
                label=f"order {_order_label(k)}")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("engine speed (rpm)")
    ax.set_zlabel("peak force (N)")
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title(title or f"Waterfall of {resp.mount_names[n]}, the mount with the largest force")
    return save(fig, path)


def write_plots(resp: OrderResponse, folder) -> list:
    """The three plots as PNG in ``folder`` (created): ``order-mount-forces.png``, ``campbell.png``,
    ``waterfall.png``; the paths written."""
    from pathlib import Path
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    return [plot_mount_forces(resp, out / "order-mount-forces.png"), plot_campbell(resp, out / "campbell.png"),
            plot_waterfall(resp, out / "waterfall.png")]
