"""Reader of the event file of ``engsim transient --event`` (TOML; SI, or the ground motion in mm).

Layout (pinned by issue 11; ``units`` an extension)::

    [event]
    name = "tip-in"
    units = "SI"                       # optional: "SI" (default) or "mm", the unit of the ground displacement
                                       # (torques are N*m, times s, in both, as the input's load cases)
    duration = 2.0                     # s of simulated time
    timestep = 0.001                   # optional (default: the command's, 1 ms)
    start_case = "wot-first-gear"      # optional: a [[load_cases]] name of the input
    [event.torque]                     # couple on the engine, N*m, global axes, piecewise linear in time
    time  = [0.0, 0.1, 0.3, 2.0]
    value = [[0, 0, 0], [0, 0, 0], [0, 1800, 0], [0, 1800, 0]]
    # or a named shape (formulas: engsim.model.event):
    # shape = "tip-in" | "tip-out" | "step" | "start" | "shift", peak = [0, 1800, 0],
    # rise_time = 0.2, start_time = 0.1 (default 0), hold_time = ... (shift only, default rise_time)
    [event.base]                       # optional ground displacement, m (mm with units = "mm"), global axes
    time = [0.0, 0.05, 0.10]
    displacement = [[0, 0, 0], [0, 0, 0.01], [0, 0, 0]]

Per-mount base inputs (the base side of a ground mount moved along one of its axes; ``height``, ``length``
and ``displacement`` in ``units``, ``speed`` in that unit per second)::

    [[event.base_inputs]]
    mount = "front"
    axis = "compression"               # optional: compression (default), lateral or fore_aft
    shape = "bump"                     # z = height/2 (1 - cos(2 pi speed (t - start_time) / length))
    height = 0.0005                    # while 0 <= speed (t - start_time) <= length, else 0
    length = 0.3
    speed = 10.0
    start_time = 0.1                   # s, optional (default 0)
    # or a table: time = [0, 0.01, 0.02], displacement = [0, 0.001, 0]

A run-up (the input needs a ``[crank_train]``: its excitation drives the run; ``[event.torque]`` is then
optional, added when given)::

    [event]
    name = "run-up"
    shape = "run-up"
    rpm = [600, 6000]                  # crank speed at the start and at the end, linear in time between
    duration = 20.0                    # s: the ramp's

Every value goes through :mod:`engsim.io.validate` (file checks, real
finite numbers in range, located one-line :class:`~engsim.errors.InputError`
messages naming the file, line, field and the fix).  Times must lie in
``[0, MAX_EVENT_TIME_S]`` and be non-decreasing (two equal times make a
jump); a table may not hold more than :data:`MAX_TABLE_POINTS` points.
"""

from __future__ import annotations

from decimal import Decimal

import numpy as np

from engsim.errors import ModelError
from engsim.io import limits
from engsim.io.validate import Where, check_values, read_input_text, show_toml, toml_array
from engsim.model.units import EXPONENTS, UNIT_SYSTEMS
from engsim.io.locate import TomlLocator
from engsim.io.toml_input import load_toml_text
from engsim.model.event import (BASE_INPUT_SHAPES, EVENT_SHAPES, MAX_RUN_UP_RPM, SHAPES, BaseInput, Event, RunUp,
                                TimeTable, TorqueShape, shape_table, zero_table)

__all__ = ["read_event", "parse_event", "MAX_TABLE_POINTS", "MAX_EVENT_TIME_S"]

#: Most points in one time table (a measured torque trace at 1 kHz over 100 s).
MAX_TABLE_POINTS = 100_000
#: Longest event and latest table time, s (an hour: far beyond any vehicle event; the step limit of
#: engsim.sim.transient bounds the cost).
MAX_EVENT_TIME_S = 3600.0

_TOP = {"event"}
_EVENT = {"name", "units", "duration", "timestep", "start_case", "torque", "base", "shape", "rpm", "base_inputs"}
_INPUT_KEYS = {"mount", "axis", "time", "displacement", "shape", "height", "length", "speed", "start_time"}
_INPUT_AXES = ("compression", "lateral", "fore_aft")
#: ``units`` -> the power of ten of the ground displacement's unit
_LENGTH_EXP = {u: EXPONENTS[u]["length"] for u in UNIT_SYSTEMS}
_TABLE_KEYS = {"time", "value"}
_SHAPE_KEYS = {"shape", "peak", "rise_time", "start_time", "hold_time"}
_BASE_KEYS = {"time", "displacement"}


def read_event(path, *, case_names=None, has_crank_train=None, mount_bases=None) -> Event:
    """Read an event file; ``case_names`` (the input's load case names), when given, must hold ``start_case``;
    ``has_crank_train`` False (the input has no ``[crank_train]``) refuses a run-up; ``mount_bases`` ({mount name:
    its base side's name}), when given, must name every base input's mount, on the ground."""
    return parse_event(read_input_text(path, utf8=True, what="event file"), path=str(path), case_names=case_names,
                       has_crank_train=has_crank_train, mount_bases=mount_bases)


def _number(where, d, key, table, fld, *, required=True, zero=False):
    """A time in seconds from ``d[key]`` (positive, or >= 0 with ``zero``); None when absent and not required."""
    w = where(fld, table, key)
    if key not in d:
        if required:
            raise w.error(f"missing key {key!r}", f"add '{key} = ...' (seconds)")
        return None
    arr, raw = toml_array(d[key], (), 0, w)
    x = float(arr)
    check_values([x], "value", lambda k: (w, show_toml(raw[0])))
    if not (x > 0 or (zero and x == 0)) or x > MAX_EVENT_TIME_S:
        raise w.error(f"{key} must be {'>= 0' if zero else 'positive'} and at most {MAX_EVENT_TIME_S:g} s, "
                      f"got {show_toml(raw[0])}", f"give {key} in seconds")
    return x


def _time_table(where, d, tname, vkey, kind, fld, exp=0):
    """A TimeTable from ``time`` and ``vkey`` = [[x, y, z], ...] of ``[event.<tname>]``."""
    tbl = f"event.{tname}"
    tw = where(f"{fld}.time", tbl, "time")
    if "time" not in d:
        raise tw.error("missing key 'time'", f"add time = [...] (s) and {vkey} = [[x, y, z], ...]")
    if vkey not in d:
        raise where(f"{fld}.{vkey}", tbl).error(f"missing key {vkey!r}", f"add {vkey} = [[x, y, z], ...], one per time")
    raw_t = d["time"]
    n = len(raw_t) if isinstance(raw_t, list) else 1
    if n > MAX_TABLE_POINTS:
        raise tw.error(f"{n} times, more than the limit of {MAX_TABLE_POINTS} (engsim.io.event.MAX_TABLE_POINTS)",
                       "resample the table")
    if n < 1:
        raise tw.error("no times", "give at least one time")
    t, flat_t = toml_array(raw_t, (n,), 0, tw)
    check_values(t.tolist(), "value", lambda k: (tw.at(f"{fld}.time[{k}]"), show_toml(flat_t[k])))
    for k, x in enumerate(t.tolist()):
        if not 0 <= x <= MAX_EVENT_TIME_S:
            raise tw.at(f"{fld}.time[{k}]").error(f"time {show_toml(flat_t[k])} s is outside 0 to "
                                                  f"{MAX_EVENT_TIME_S:g} s", "times start at 0 (the run's start)")
    vw = where(f"{fld}.{vkey}", tbl, vkey)
    raw_v = d[vkey]
    if isinstance(raw_v, list) and len(raw_v) != n:
        raise vw.error(f"{len(raw_v)} rows for {n} times", f"give one [x, y, z] per time")
    v, flat_v = toml_array(raw_v, (n, 3), exp, vw)
    check_values(v.ravel().tolist(), kind,
                 lambda k: (vw.at(f"{fld}.{vkey}[{k // 3}][{k % 3}]"), show_toml(flat_v[k])))
    try:
        return TimeTable(time=t, value=v)
    except ModelError as exc:
        sub = exc.field if exc.field.startswith("time") else "time"
        raise where(f"{fld}.{sub}", tbl, "time").error(exc.message, exc.hint) from None


def _torque(where, ev, duration) -> tuple:
    """The ``[event.torque]`` table: (its TimeTable, the named TorqueShape or None)."""
    tq = ev.get("torque")
    tqw = where("event.torque", "event.torque")
    if tq is None:
        raise tqw.error("missing [event.torque] table", "give time = [...] and value = [[...]], or shape = \"tip-in\", "
                                                       "peak = [0, 1800, 0], rise_time = 0.2")
    if not isinstance(tq, dict):
        raise tqw.error(f"torque must be a table [event.torque], got {show_toml(tq)}", "write [event.torque]")
    shape = None
    if "shape" in tq:
        for k in tq:
            if k not in _SHAPE_KEYS:
                raise where(f"event.torque.{k}", "event.torque", k).error(
                    f"unknown key {k!r} with a named shape", f"a shape has the keys {', '.join(sorted(_SHAPE_KEYS))}"
                    + (" (time/value make a table instead of a shape)" if k in _TABLE_KEYS else ""))
        s = tq["shape"]
        shw = where("event.torque.shape", "event.torque", "shape")
        if not isinstance(s, str) or s not in SHAPES:
            raise shw.error(f"unknown torque shape {show_toml(s)}", f"choose one of {', '.join(SHAPES)} (a string)")
        pw = where("event.torque.peak", "event.torque", "peak")
        if "peak" not in tq:
            raise pw.error("missing key 'peak'", "give the peak couple, N*m, global axes: peak = [0, 1800, 0]")
        peak, flat_p = toml_array(tq["peak"], (3,), 0, pw)
        check_values(peak.tolist(), "torque", lambda k: (pw.at(f"event.torque.peak[{k}]"), show_toml(flat_p[k])))
        start = _number(where, tq, "start_time", "event.torque", "event.torque.start_time", required=False, zero=True) or 0.0
        if s == "step":
            if "rise_time" in tq or "hold_time" in tq:
                k = "rise_time" if "rise_time" in tq else "hold_time"
                raise where(f"event.torque.{k}", "event.torque", k).error(
                    f"a step has no {k}", 'remove it, or use shape = "tip-in" for a ramp')
            rise = 0.0
        else:
            rise = _number(where, tq, "rise_time", "event.torque", "event.torque.rise_time")
        hold = None
        if "hold_time" in tq:
            if s != "shift":
                raise where("event.torque.hold_time", "event.torque", "hold_time").error(
                    f"hold_time belongs to the shift shape, not {s}", "remove it")
            hold = _number(where, tq, "hold_time", "event.torque", "event.torque.hold_time", zero=True)
        shape = TorqueShape(shape=s, peak=tuple(peak.tolist()), rise_time=rise, start_time=start, hold_time=hold)
        torque = shape_table(shape, duration)
    else:
        for k in tq:
            if k not in _TABLE_KEYS:
                raise where(f"event.torque.{k}", "event.torque", k).error(
                    f"unknown key {k!r}", "give time = [...] and value = [[...]], or a named shape with shape = ...")
        torque = _time_table(where, tq, "torque", "value", "torque", "event.torque")
    return torque, shape


def _base(where, ev, units):
    """The optional ``[event.base]`` ground displacement (a TimeTable) or None."""
    base = None
    if "base" in ev:
        bd = ev["base"]
        bw = where("event.base", "event.base")
        if not isinstance(bd, dict):
            raise bw.error(f"base must be a table [event.base], got {show_toml(bd)}", "write [event.base]")
        for k in bd:
            if k not in _BASE_KEYS:
                raise where(f"event.base.{k}", "event.base", k).error(
                    f"unknown key {k!r}", "the ground motion has the keys time and displacement "
                                          f"({'mm' if units == 'mm' else 'm'})")
        base = _time_table(where, bd, "base", "displacement", "length", "event.base", exp=_LENGTH_EXP[units])
        if float(np.abs(base.value_array).max()) > limits.LENGTH_MAX:
            raise bw.error("ground displacement out of range", f"give the displacement in {'mm' if units == 'mm' else 'm'}")
    return base


def _run_up(where, ev, duration, has_crank_train):
    """The run-up of ``shape = "run-up"`` and ``rpm = [start, end]`` in ``[event]``, or None without ``shape``."""
    if "shape" not in ev:
        if "rpm" in ev:
            raise where("event.rpm", "event", "rpm").error("rpm belongs to a run-up",
                                                           'add shape = "run-up", or remove rpm')
        return None
    s = ev["shape"]
    shw = where("event.shape", "event", "shape")
    if not isinstance(s, str) or s not in EVENT_SHAPES:
        raise shw.error(f"unknown event shape {show_toml(s)}", f"choose {', '.join(EVENT_SHAPES)} (a string); "
                        "a torque shape goes in [event.torque]")
    if has_crank_train is False:
        raise shw.error("a run-up needs the input's [crank_train] (its excitation drives the run)",
                        "add [crank_train] to the input file, or give another event")
    rw = where("event.rpm", "event", "rpm")
    if "rpm" not in ev:
        raise rw.error("missing key 'rpm'", "give the crank speeds at the start and the end: rpm = [600, 6000]")
    raw = ev["rpm"]
    if not isinstance(raw, list) or len(raw) != 2:
        raise rw.error(f"rpm must be two numbers [start, end], got {show_toml(raw)}", "e.g. rpm = [600, 6000]")
    rpm, flat = toml_array(raw, (2,), 0, rw)
    check_values(rpm.tolist(), "value", lambda k: (rw.at(f"event.rpm[{k}]"), show_toml(flat[k])))
    for k, v in enumerate(rpm.tolist()):
        if not 0 < v <= MAX_RUN_UP_RPM:
            raise rw.at(f"event.rpm[{k}]").error(f"rpm must be positive and at most {MAX_RUN_UP_RPM:g}, got "
                                                 f"{show_toml(flat[k])}", "e.g. rpm = [600, 6000]")
    return RunUp(rpm_start=float(rpm[0]), rpm_end=float(rpm[1]), duration=duration)


def _base_inputs(path, loc, ev, units, mount_bases) -> tuple:
    """The ``[[event.base_inputs]]`` (BaseInput each), checked against ``mount_bases`` when given."""
    raw = ev.get("base_inputs")
    if raw is None:
        return ()
    tbl = "event.base_inputs"
    if not isinstance(raw, list) or not all(isinstance(r, dict) for r in raw):
        raise Where(path, lambda: loc.find(None, None, "base_inputs"), tbl).error(
            f"base_inputs must be tables [[event.base_inputs]], got {show_toml(raw)}", "write [[event.base_inputs]]")
    exp = _LENGTH_EXP[units]
    unit = "mm" if units == "mm" else "m"
    out = []
    for i, d in enumerate(raw):
        def at(key, i=i):
            return Where(path, lambda: loc.find(tbl, i, key), f"{tbl}[{i}].{key}" if key else f"{tbl}[{i}]")
        for k in d:
            if k not in _INPUT_KEYS:
                raise at(k).error(f"unknown key {k!r}", f"a base input has the keys {', '.join(sorted(_INPUT_KEYS))}")
        if "mount" not in d:
            raise at(None).error("missing key 'mount'", 'name the mount whose base moves: mount = "front"')
        mount = d["mount"]
        if not isinstance(mount, str):
            raise at("mount").error(f"mount must be a mount name, got {show_toml(mount)}", 'e.g. mount = "front"')
        if mount_bases is not None:
            if mount not in mount_bases:
                raise at("mount").error(f"unknown mount {mount!r}", f"the input's mounts: {', '.join(mount_bases)}")
            if mount_bases[mount] != "ground":
                raise at("mount").error(f"mount {mount!r} sits on the body {mount_bases[mount]!r}, not the ground",
                                        "a base input moves a ground mount's base; choose a mount on the ground")
        axis = d.get("axis", "compression")
        if axis not in _INPUT_AXES:
            raise at("axis").error(f"unknown axis {show_toml(axis)}", f"choose {', '.join(_INPUT_AXES)}")
        has_table = "time" in d or "displacement" in d
        has_shape = any(k in d for k in ("shape", "height", "length", "speed", "start_time"))
        if has_table and has_shape:
            k = next(k for k in ("shape", "height", "length", "speed", "start_time") if k in d)
            raise at(k).error(f"{k} with a time/displacement table", "give a table or shape = \"bump\", not both")
        if not has_table and not has_shape:
            raise at(None).error("missing the motion", "give time = [...] and displacement = [...], or shape = "
                                 "\"bump\" with height, length, speed and start_time")

        def number(key, e, required=True, i=i):
            w = at(key)
            if key not in d:
                if required:
                    raise w.error(f"missing key {key!r}", f"add '{key} = ...'")
                return 0.0
            arr, flat = toml_array(d[key], (), e, w)
            x = float(arr)
            check_values([x], "value", lambda k: (w, show_toml(flat[0])))
            return x

        try:
            if has_table:
                for key in ("time", "displacement"):
                    if key not in d:
                        raise at(key).error(f"missing key {key!r}", "give time = [...] (s) and displacement = [...] "
                                            f"({unit}), one per time")
                rt, rz = d["time"], d["displacement"]
                n = len(rt) if isinstance(rt, list) else 1
                if n > MAX_TABLE_POINTS:
                    raise at("time").error(f"{n} times, more than the limit of {MAX_TABLE_POINTS}", "resample the table")
                t, flat_t = toml_array(rt, (n,), 0, at("time"))
                check_values(t.tolist(), "value", lambda k: (at("time"), show_toml(flat_t[k])))
                if np.any(t < 0) or np.any(t > MAX_EVENT_TIME_S):
                    raise at("time").error(f"times must lie in 0 to {MAX_EVENT_TIME_S:g} s", "times start at 0")
                if isinstance(rz, list) and len(rz) != n:
                    raise at("displacement").error(f"{len(rz)} displacements for {n} times", "give one per time")
                z, flat_z = toml_array(rz, (n,), exp, at("displacement"))
                check_values(z.tolist(), "length", lambda k: (at("displacement"), show_toml(flat_z[k])))
                b = BaseInput(mount=mount, axis=_INPUT_AXES.index(axis), time=tuple(t.tolist()),
                              displacement=tuple(z.tolist()))
            else:
                s = d.get("shape")
                if s is None:
                    raise at(None).error("missing key 'shape'", 'add shape = "bump"')
                if s not in BASE_INPUT_SHAPES:
                    raise at("shape").error(f"unknown base input shape {show_toml(s)}",
                                            f"choose {', '.join(BASE_INPUT_SHAPES)} (a string), or give a table")
                b = BaseInput(mount=mount, axis=_INPUT_AXES.index(axis), height=number("height", exp),
                              length=number("length", exp), speed=number("speed", exp),
                              start_time=number("start_time", 0, required=False))
        except ModelError as exc:
            key = exc.field.split(".")[-1] if exc.field else None
            key = key if key in _INPUT_KEYS else None
            raise at(key).error(exc.message, exc.hint or "see the docs' base input section") from None
        out.append(b)
    return tuple(out)


def parse_event(text: str, *, path: str = "<event.toml>", case_names=None, has_crank_train=None,
                mount_bases=None) -> Event:
    """Parse event TOML text (see the module docstring); ``has_crank_train``, ``mount_bases`` as for
    :func:`read_event`."""
    path = str(path)
    doc = load_toml_text(text, path, parse_float=Decimal)
    loc = TomlLocator(text)

    def where(fld, table=None, key=None):
        return Where(path, lambda: loc.find(table, None, key), fld)

    for k in doc:
        if k not in _TOP:
            raise where(k, key=k).error(f"unknown key {k!r}", "an event file holds one [event] table")
    ev = doc.get("event")
    if not isinstance(ev, dict):
        raise where("event").error("missing [event] table" if ev is None else "event must be a table [event]",
                                   'start the file with [event], name = "tip-in", duration = 2.0')
    for k in ev:
        if k not in _EVENT:
            raise where(f"event.{k}", "event", k).error(f"unknown key {k!r}", f"allowed keys: {', '.join(sorted(_EVENT))}")

    units = ev.get("units", "SI")
    if not isinstance(units, str) or units not in _LENGTH_EXP:
        raise where("event.units", "event", "units").error(
            f"unknown units {show_toml(units)}", 'use units = "SI" or "mm" (the unit of the ground displacement)')
    name = ev.get("name")
    nw = where("event.name", "event", "name")
    if name is None:
        raise nw.error("missing key 'name'", 'name the event: name = "tip-in"')
    if not isinstance(name, str):
        raise nw.error(f"name must be a string, got {show_toml(name)}", 'e.g. name = "tip-in"')
    duration = _number(where, ev, "duration", "event", "event.duration")
    timestep = _number(where, ev, "timestep", "event", "event.timestep", required=False)
    start_case = ev.get("start_case")
    sw = where("event.start_case", "event", "start_case")
    if start_case is not None:
        if not isinstance(start_case, str) or not start_case:
            raise sw.error(f"start_case must be the name of a load case, got {show_toml(start_case)}",
                           'e.g. start_case = "wot-first-gear"')
        if case_names is not None and start_case not in case_names:
            known = ", ".join(case_names) or "none (the input has no [[load_cases]])"
            raise sw.error(f"unknown load case {start_case!r}", f"the input's load cases: {known}")

    run_up = _run_up(where, ev, duration, has_crank_train)
    if run_up is not None and "torque" not in ev:
        torque, shape = zero_table(), None
    else:
        torque, shape = _torque(where, ev, duration)
    base = _base(where, ev, units)
    inputs = _base_inputs(path, loc, ev, units, mount_bases)
    try:
        return Event(name=name, duration=duration, torque=torque, timestep=timestep, base=base,
                     start_case=start_case, shape=shape, run_up=run_up, base_inputs=inputs)
    except ModelError as exc:
        key = exc.field.split(".")[-1]
        raise where(exc.field, "event", key).error(exc.message, exc.hint) from None
