"""Speed of the order response: 217 rpm (600..6000 step 25) x 8 orders on the cradle example (2 bodies).

``engsim.analysis.orders.order_response_from_loads`` solves every (rpm, order) point as one stack; the
baseline, run in the same process, calls it once per point (the same physics, a plain loop).  The crank
train is the cradle example's ``[crank_train]`` when it has one, else the V-6's of ``v6-diesel-crank`` (the
same engine) read onto the cradle model; its loads come from ``engsim.analysis.excitation.order_loads`` and
the whole ``order_response`` (excitation included) is timed.  Without any crank train, synthetic loads on
the engine and a rotating inertia of 0.25 kg*m^2 stand in.  Without plots, as the command's target
(under 2 s) is stated.

Not a test: ``python benchmarks/orders_sweep.py``.
"""

from __future__ import annotations

import platform
import sys
import time

import numpy as np

from engsim.analysis import orders
from engsim.examples import example_path
from engsim.workflows.inputs import read_input

from _timing import best_of_with_result  # benchmarks/ is the script folder

EXAMPLE = "v6-diesel-cradle"
ORDERS = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.5, 6.0)


def _crank_train(path, system):
    """(crank train, where it came from), or (None, "") without one."""
    try:
        from engsim.io.crank_train import read_crank_train
    except ImportError:
        return None, ""
    ct = read_crank_train(path, system)
    if ct is not None:
        return ct, EXAMPLE
    try:
        other = example_path("v6-diesel-crank")
    except Exception:  # an engsim without that example
        return None, ""
    return read_crank_train(other, system), "v6-diesel-crank's"


def main() -> int:
    path = example_path(EXAMPLE)
    system = read_input(path)
    rpms = orders.rpm_range(600.0, 6000.0, 25.0)
    ct, source = _crank_train(path, system)
    if ct is not None:
        from engsim.analysis.excitation import order_loads
        what = f"order_response ({source} crank train: excitation and response)"
        loads = order_loads(system, ct, rpms, ORDERS)
        spin = dict(rotating_inertia=ct.rotating_inertia, spin_axis=ct.crank_axis, spin_body=ct.body)

        def whole():
            return orders.order_response(system, ct, rpms, ORDERS)
    else:
        what = "order_response_from_loads (synthetic loads, J = 0.25 kg*m^2)"
        rng = np.random.default_rng(0)
        loads = np.zeros((len(rpms), len(ORDERS), system.n_dof), complex)
        loads[..., :6] = rng.normal(size=(len(rpms), len(ORDERS), 6)) * (rpms[:, None, None] / 1000) ** 2 * 100
        spin = dict(rotating_inertia=0.25)

        def whole():
            return orders.order_response_from_loads(system, rpms, ORDERS, loads, **spin)

    def loop():
        return [orders.order_response_from_loads(system, [r], [k], loads[i, j][None, None], **spin)
                for i, r in enumerate(rpms) for j, k in enumerate(ORDERS)]

    t_stack, resp = best_of_with_result(whole, repeat=5)
    t0 = time.perf_counter()
    loop()
    t_loop = time.perf_counter() - t0
    print(f"engsim orders sweep: {EXAMPLE}, {system.n_bodies} bodies, {len(rpms)} rpm x {len(ORDERS)} orders "
          f"= {resp.cg.shape[0] * resp.cg.shape[1]} points; {platform.processor() or platform.machine()}, "
          f"Python {sys.version.split()[0]}")
    print(f"  {what}: {t_stack:.3f} s (best of 5)")
    print(f"  per-point loop baseline: {t_loop:.3f} s; ratio stacked / loop = {t_stack / t_loop:.3f}")
    print(f"  target: under 2 s -> {'met' if t_stack < 2.0 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
