"""The crank train's sections: its excitation by engine order at one speed (the total and its parts), the
Campbell diagram (natural frequencies against rpm, the order lines, their crossings) and each mount's force by
order over rpm.  Formats an :class:`engsim.analysis.excitation.Excitation` and an
:class:`engsim.analysis.orders.OrderResponse` computed before; the plots are :mod:`engsim.report.orders`'s."""

from __future__ import annotations

import numpy as np

from engsim.report.html.page import FREQUENCY_DECIMALS, paragraph, table

__all__ = ["excitation_html", "campbell_html", "order_forces_html"]

#: Round-off: a force or moment below this share of the table's largest is shown as 0 (without a phase), a
#: part below it everywhere is left out of the parts table, an order whose mount forces stay below it is
#: "not excited" (a flat crank's first order, say: zero but for round-off).
ROUND_OFF = 1e-9


def _order(k: float) -> str:
    return f"{k:g}"


def _components(z, top) -> tuple:
    """``(magnitudes, phases in degrees)`` of complex ``z``, round-off (below ``ROUND_OFF * top``) as 0
    without a phase."""
    mags = [float(v) if v > ROUND_OFF * top else 0.0 for v in np.abs(z)]
    phases = [float(np.degrees(np.angle(v))) if m > 0 else None for v, m in zip(z, mags)]
    return mags, phases


def excitation_html(exc) -> str:
    """The load on the crank train's body by order at ``exc.rpm`` (magnitude and phase of each force and
    moment component), then its parts (gas, reciprocating, rotating, counterweight, balance shaft)."""
    axes = ("x", "y", "z")
    o = [paragraph(f"The crank train's load on the {exc.body} at {exc.rpm:g} rpm, by engine order, at its C.G. "
                   f"({', '.join(f'{c:g}' for c in exc.cg)}) m, in the reference axes: F(t) = |F| cos(k \u03c9 t + "
                   "phase), \u03c9 the crank speed, phases against crank angle 0. The mean torque goes to the "
                   "driveline and is not shown.")]
    head = (["order"] + [f"|F{a}| (N)" for a in axes] + [f"F{a} phase (deg)" for a in axes]
            + [f"|M{a}| (N m)" for a in axes] + [f"M{a} phase (deg)" for a in axes])
    top_f = max((float(np.abs(ol.force).max()) for ol in exc.orders), default=0.0)
    top_m = max((float(np.abs(ol.moment).max()) for ol in exc.orders), default=0.0)
    rows = []
    for ol in exc.orders:
        (fm, fp), (mm, mp) = _components(ol.force, top_f), _components(ol.moment, top_m)
        rows.append([_order(ol.order)] + fm + fp + mm + mp)
    o.append(table(head, rows, formats=[None] + [".4g"] * 3 + [".1f"] * 3 + [".4g"] * 3 + [".1f"] * 3,
                   tid="excitation", caption=f"Engine excitation by order at {exc.rpm:g} rpm"))
    rows = []
    for part, loads in exc.parts.items():
        for ol in loads:
            forces, moments = _components(ol.force, top_f)[0], _components(ol.moment, top_m)[0]
            if max(forces + moments) > 0:
                rows.append([part.replace("_", " "), _order(ol.order)] + forces + moments)
    head = ["part", "order"] + [f"|F{a}| (N)" for a in axes] + [f"|M{a}| (N m)" for a in axes]
    o.append(table(head, rows, formats=[None, None] + [".4g"] * 6, tid="excitation-parts", sortable=True,
                   caption="The excitation's parts (the parts of an order sum to its total, as complex amplitudes; "
                           "parts that are zero left out)"))
    return "\n".join(o)


def _excited(resp) -> np.ndarray:
    """(no,) bool: the orders whose mount force rises above round-off somewhere in the sweep."""
    peak = resp.peak_mount_force()
    return peak.max(axis=(0, 2)) > ROUND_OFF * float(peak.max())


def campbell_html(resp, plots) -> str:
    """The Campbell diagram of ``resp`` and the table of its crossings."""
    from engsim.report import orders as P
    gyro = (f"The natural frequencies depend on rpm: the crank train's {resp.rotating_inertia:g} kg m\u00b2 spin "
            "couples the rotations (gyroscopic)." if resp.gyroscopic else
            "No spinning inertia: the natural frequencies do not depend on rpm.")
    o = [paragraph(f"{resp.rpm[0]:g}\u2013{resp.rpm[-1]:g} rpm, {len(resp.rpm)} speeds, orders "
                   f"{', '.join(_order(k) for k in resp.orders)}. {gyro}")]
    o.append(plots.figure(P.plot_campbell, resp, caption="Campbell diagram: natural frequencies against engine "
                                                         "speed, the order lines dashed, their crossings marked"))
    excited = dict(zip(resp.orders.tolist(), _excited(resp).tolist()))
    rows = [[c.mode, _order(c.order), float(c.rpm), float(c.frequency_hz), excited[c.order]]
            for c in resp.crossings]
    o.append(table(["mode", "order", "rpm", "frequency (Hz)", "order excited"], rows,
                   formats=[".0f", None, ".0f", f".{FREQUENCY_DECIMALS}f", None], tid="campbell-crossings",
                   sortable=True, caption="Where an order line crosses a natural frequency (interpolated within the "
                                          "rpm grid); an order not excited passes no mount force above round-off")
             if rows else paragraph("No order line crosses a natural frequency in this speed range."))
    return "\n".join(o)


def order_forces_html(resp, plots) -> str:
    """Each mount's force by order against rpm (the plot), and its largest force per order over the sweep."""
    from engsim.report import orders as P
    peak = resp.peak_mount_force()  # (nr, no, m): the force ellipse's semi-major axis
    o = [paragraph("The largest force each mount passes to its base over a cycle of each order (the force "
                   "ellipse's semi-major axis), every mount model included.")]
    o.append(plots.figure(P.plot_mount_forces, resp, caption="Peak force each mount passes to its base, per "
                                                             "engine order, against engine speed"))
    head = ["mount"] + [f"order {_order(k)} max (N)" for k in resp.orders] + ["largest (N)", "at order", "at rpm"]
    floor = ROUND_OFF * float(peak.max())
    rows = []
    for i, name in enumerate(resp.mount_names):
        p = peak[:, :, i]
        r, k = np.unravel_index(int(np.argmax(p)), p.shape)
        rows.append([name] + [float(v) if v > floor else 0.0 for v in p.max(axis=0)]
                    + [float(p[r, k]), _order(resp.orders[k]), float(resp.rpm[r])])
    o.append(table(head, rows, formats=[None] + [".4g"] * (len(resp.orders) + 1) + [None, ".0f"],
                   tid="order-mount-forces", sortable=True,
                   caption=f"Each mount's largest force per order over {resp.rpm[0]:g}\u2013{resp.rpm[-1]:g} rpm"))
    return "\n".join(o)

