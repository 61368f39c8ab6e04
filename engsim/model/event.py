"""A transient event (``engsim transient --event``): frozen, validated dataclasses, SI units.

An event is a drive torque on the engine as a function of time (a couple in
the global axes, piecewise linear in time), optionally a ground displacement
(road input, piecewise linear in time), a duration, an optional timestep and
an optional start load case.  A named torque shape is turned into its table
here (:func:`shape_table`), so every event is tables:

``step``
    0 before ``start_time``, ``peak`` from it on (a jump; no ``rise_time``).
``tip-in``
    0 before ``start_time``, a linear ramp to ``peak`` over ``rise_time``, then ``peak``.
``tip-out``
    ``peak`` before ``start_time``, a linear ramp to 0 over ``rise_time``, then 0
    (the run starts at the equilibrium under ``peak``).
``start``
    engine start: one triangular pulse, 0 before ``start_time``, ``peak`` at
    ``start_time + rise_time``, 0 again at ``start_time + 2 rise_time``.
``shift``
    a gear shift's torque interruption: ``peak`` before ``start_time``, a ramp
    to 0 over ``rise_time``, 0 held for ``hold_time`` (default ``rise_time``),
    a ramp back to ``peak`` over ``rise_time`` (the run starts at the equilibrium
    under ``peak``).

A table holds its first value before its first time and its last value after
its last time; two equal consecutive times make a jump (the later value holds
from that time on).

A run-up (the event's ``shape = "run-up"``, :class:`RunUp`) is not a torque
shape: the crank speed ramps linearly from ``rpm[0]`` to ``rpm[1]`` over the
event's duration, ``w(t) = w0 + alpha t`` with ``alpha = (w1 - w0) / duration``,
and the crank angle is its integral ``phi(t) = w0 t + alpha t^2 / 2``
(``phi(0) = 0``); the crank train's excitation at the instantaneous speed drives
the run (:mod:`engsim.sim.transient`).  Its torque table is zero unless the
event file gives one (then added).

A base input (``[[event.base_inputs]]``, :class:`BaseInput`) moves the base side of one ground mount along one
of its axes (default compression) by ``z(t)``: a table (piecewise linear; no jump in displacement), or the
bump ``z = height/2 (1 - cos(2 pi speed (t - start_time) / length))`` while
``0 <= speed (t - start_time) <= length``, else 0 (``height``, ``length`` in m, ``speed`` in m/s here).
``[event.base]`` (the whole ground) keeps its meaning; a mount's input adds to it.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Optional

import numpy as np

from engsim.errors import ModelError

__all__ = ["TimeTable", "TorqueShape", "Event", "SHAPES", "EVENT_SHAPES", "RunUp", "shape_table",
           "zero_table", "MAX_RUN_UP_RPM", "BaseInput", "BASE_INPUT_SHAPES", "bump"]

#: The named shapes of a base input (``[[event.base_inputs]] shape = ...``).
BASE_INPUT_SHAPES = ("bump",)

#: The named torque shapes (see the module docstring for each formula).
SHAPES = ("tip-in", "tip-out", "step", "start", "shift")
#: The named shapes of a whole event (``[event] shape = ...``): a speed sweep driven by the crank train.
EVENT_SHAPES = ("run-up",)
#: Highest crank speed of a run-up, rpm (as the order response's: no piston engine turns 100,000 rpm).
MAX_RUN_UP_RPM = 1e5

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*")


@dataclass(frozen=True)
class TimeTable:
    """A 3-vector piecewise linear in time.

    time : (k,) float, s -- non-decreasing, ``k >= 1``; at most two equal in a row (a jump)
    value : (k, 3) float -- the value at each time (N*m, or m for a displacement)
    """

    time: tuple
    value: tuple

    def __post_init__(self):
        t = np.asarray(self.time, float)
        v = np.asarray(self.value, float)
        if t.ndim != 1 or t.size < 1:
            raise ModelError(f"expected one or more times, got shape {t.shape}", field="time")
        if v.shape != (t.size, 3):
            raise ModelError(f"expected {t.size} values of 3 numbers (one per time), got shape {v.shape}",
                             field="value")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise ModelError("a time or a value is not finite", field="time")
        dt = np.diff(t)
        if np.any(dt < 0):
            i = int(np.argmax(dt < 0)) + 1
            raise ModelError(f"times decrease ({t[i - 1]:g} then {t[i]:g} s)", field=f"time[{i}]",
                             hint="list the times in increasing order (two equal times make a jump)")
        if np.any((dt[1:] == 0) & (dt[:-1] == 0)):
            i = int(np.argmax((dt[1:] == 0) & (dt[:-1] == 0))) + 2
            raise ModelError(f"three equal times in a row ({t[i]:g} s)", field=f"time[{i}]",
                             hint="a jump needs two equal times, no more")
        object.__setattr__(self, "time", tuple(t.tolist()))
        object.__setattr__(self, "value", tuple(tuple(row) for row in v.tolist()))

    @property
    def time_array(self) -> np.ndarray:
        return np.array(self.time)

    @property
    def value_array(self) -> np.ndarray:
        return np.array(self.value).reshape(-1, 3)

    @property
    def first(self) -> np.ndarray:
        """(3,): the value before the first change (the run's start equilibrium holds it)."""
        return self.value_array[0]

    def at(self, t) -> np.ndarray:
        """(..., 3): the value at times ``t`` (right-continuous at a jump)."""
        t = np.asarray(t, float)
        ts, vs = self.time_array, self.value_array
        # right-continuous: at a jump time the later value; np.interp takes the last equal time's value
        # only when searching from the right, so interpolate on the index of the last time <= t
        idx = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, ts.size - 1)
        nxt = np.minimum(idx + 1, ts.size - 1)
        span = ts[nxt] - ts[idx]
        w = np.where(span > 0, (t - ts[idx]) / np.where(span > 0, span, 1.0), 0.0)
        w = np.clip(w, 0.0, 1.0)[..., None]
        return vs[idx] * (1 - w) + vs[nxt] * w

    def integral(self, t) -> np.ndarray:
        """(..., 3): the integral of the value from time 0 to ``t`` (exact for the piecewise-linear table)."""
        return self._primitive(t) - self._primitive(0.0)

    def _primitive(self, t) -> np.ndarray:
        """(..., 3): the integral from the first time to ``t`` (negative before it)."""
        t = np.asarray(t, float)
        ts, vs = self.time_array, self.value_array
        g = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (vs[:-1] + vs[1:]) * np.diff(ts)[:, None], axis=0)])
        j = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, ts.size - 1)  # a jump: the later entry
        before = t < ts[0]
        f = self.at(t)
        inside = g[j] + 0.5 * (vs[j] + f) * (t - ts[j])[..., None]
        return np.where(before[..., None], (t - ts[0])[..., None] * vs[0], inside)

    def step_means(self, nstep: int, timestep: float) -> np.ndarray:
        """(nstep, 3): the mean value over each step ``[n h, (n + 1) h]`` (exact for the table: a jump
        inside a step counts with its share of the step)."""
        edges = np.arange(nstep + 1) * float(timestep)
        cum = self.integral(edges)
        return np.diff(cum, axis=0) / float(timestep)

    def slope_at(self, t) -> np.ndarray:
        """(..., 3): the right-hand derivative at times ``t`` (0 outside the table and on holds)."""
        t = np.asarray(t, float)
        ts, vs = self.time_array, self.value_array
        idx = np.searchsorted(ts, t, side="right") - 1
        ok = (idx >= 0) & (idx < ts.size - 1)
        i = np.clip(idx, 0, max(ts.size - 2, 0))
        if ts.size < 2:
            return np.zeros(t.shape + (3,))
        span = ts[i + 1] - ts[i]
        slope = (vs[i + 1] - vs[i]) / np.where(span > 0, span, 1.0)[..., None]
        return np.where((ok & (span > 0))[..., None], slope, 0.0)


@dataclass(frozen=True)
class TorqueShape:
    """A named torque shape as the event file gave it (kept for the report; the table is what runs)."""

    shape: str
    peak: tuple
    rise_time: float = 0.0
    start_time: float = 0.0
    hold_time: Optional[float] = None


def _positive(value, fld, *, zero=False):
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value < 0 or (value == 0 and not zero):
        raise ModelError(f"expected a {'non-negative' if zero else 'positive'} number of seconds, got {value!r}",
                         field=fld)
    return float(value)


def shape_table(shape: TorqueShape, duration: float) -> TimeTable:
    """The :class:`TimeTable` of a named shape (formulas in the module docstring)."""
    if shape.shape not in SHAPES:
        raise ModelError(f"unknown torque shape {shape.shape!r}", field="event.torque.shape",
                         hint=f"choose one of {', '.join(SHAPES)}")
    p = np.asarray(shape.peak, float)
    z = np.zeros(3)
    t0, r = float(shape.start_time), float(shape.rise_time)
    hold = r if shape.hold_time is None else float(shape.hold_time)
    if shape.shape == "step":
        pts = [(0.0, z), (t0, z), (t0, p)]
    elif shape.shape == "tip-in":
        pts = [(0.0, z), (t0, z), (t0 + r, p)]
    elif shape.shape == "tip-out":
        pts = [(0.0, p), (t0, p), (t0 + r, z)]
    elif shape.shape == "start":
        pts = [(0.0, z), (t0, z), (t0 + r, p), (t0 + 2 * r, z)]
    else:  # shift
        pts = [(0.0, p), (t0, p), (t0 + r, z), (t0 + r + hold, z), (t0 + 2 * r + hold, p)]
    # drop a repeated leading point (start_time 0): two equal times with equal values say nothing
    out = [pts[0]]
    for t, v in pts[1:]:
        if t == out[-1][0] and np.array_equal(v, out[-1][1]):
            continue
        out.append((t, v))
    return TimeTable(time=tuple(t for t, _ in out), value=tuple(tuple(v) for _, v in out))


def zero_table() -> TimeTable:
    """The table of no torque (a run-up's, when its event file gives none)."""
    return TimeTable(time=(0.0,), value=((0.0, 0.0, 0.0),))


@dataclass(frozen=True)
class RunUp:
    """A run-up: the crank speed linear in time from ``rpm_start`` to ``rpm_end`` over ``duration``.

    Attributes
    ----------
    rpm_start, rpm_end : float
        Crank speed at the start and at the end, rev/min, positive (a run-down when ``rpm_end < rpm_start``).
    duration : float
        s, positive: the event's duration.
    """

    rpm_start: float
    rpm_end: float
    duration: float

    def __post_init__(self):
        for fld, v in (("event.rpm[0]", self.rpm_start), ("event.rpm[1]", self.rpm_end)):
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            if not ok or not 0 < v <= MAX_RUN_UP_RPM:
                raise ModelError(f"a run-up's speed must be a positive number of rpm up to {MAX_RUN_UP_RPM:g}, "
                                 f"got {v!r}", field=fld, hint="give rpm = [start, end], e.g. rpm = [600, 6000]")
        object.__setattr__(self, "rpm_start", float(self.rpm_start))
        object.__setattr__(self, "rpm_end", float(self.rpm_end))
        object.__setattr__(self, "duration", _positive(self.duration, "event.duration"))

    @property
    def omega_start(self) -> float:
        """rad/s at t = 0."""
        return 2 * math.pi * self.rpm_start / 60.0

    @property
    def alpha(self) -> float:
        """The crank's angular acceleration, rad/s^2."""
        return 2 * math.pi * (self.rpm_end - self.rpm_start) / 60.0 / self.duration

    def rpm_at(self, t) -> np.ndarray:
        """Crank speed (rpm) at times ``t`` (s); held at the ends outside ``[0, duration]``."""
        t = np.clip(np.asarray(t, float), 0.0, self.duration)
        return self.rpm_start + (self.rpm_end - self.rpm_start) * t / self.duration

    def phase_at(self, t) -> np.ndarray:
        """Crank angle ``phi(t) = w0 t + alpha t^2 / 2`` (rad) at times ``t`` in ``[0, duration]``."""
        t = np.asarray(t, float)
        return self.omega_start * t + 0.5 * self.alpha * t * t


def bump(t, height: float, length: float, speed: float, start_time: float = 0.0):
    """The bump's displacement, velocity and acceleration at times ``t`` (module docstring; SI)."""
    t = np.asarray(t, float)
    w = 2 * math.pi * speed / length
    s = speed * (t - start_time)
    on = (s >= 0) & (s <= length)
    arg = w * (t - start_time)
    z = np.where(on, 0.5 * height * (1 - np.cos(arg)), 0.0)
    v = np.where(on, 0.5 * height * w * np.sin(arg), 0.0)
    a = np.where(on, 0.5 * height * w * w * np.cos(arg), 0.0)
    return z, v, a


@dataclass(frozen=True)
class BaseInput:
    """A prescribed motion of one ground mount's base side along one of its axes.

    mount : str -- a mount whose base is the ground
    axis : int -- 0, 1, 2: compression, lateral, fore_aft (the mount's axes)
    time, displacement : tuples or None -- a table (s, m): piecewise linear, held outside, no two equal times
    height, length, speed, start_time : float or None -- the bump (m, m, m/s, s), when no table
    """

    mount: str
    axis: int = 0
    time: Optional[tuple] = None
    displacement: Optional[tuple] = None
    height: Optional[float] = None
    length: Optional[float] = None
    speed: Optional[float] = None
    start_time: float = 0.0

    def __post_init__(self):
        if self.axis not in (0, 1, 2):
            raise ModelError(f"axis must be 0, 1 or 2, got {self.axis!r}", field="event.base_inputs.axis")
        if (self.time is None) == (self.height is None):
            raise ModelError("give a time/displacement table or a bump, not both or neither",
                             field="event.base_inputs")
        if self.time is not None:
            t = np.asarray(self.time, float)
            z = np.asarray(self.displacement, float)
            if t.ndim != 1 or t.size < 1 or z.shape != t.shape:
                raise ModelError("expected one displacement per time", field="event.base_inputs.displacement")
            if not (np.all(np.isfinite(t)) and np.all(np.isfinite(z))):
                raise ModelError("a time or a displacement is not finite", field="event.base_inputs.time")
            if np.any(np.diff(t) <= 0):
                raise ModelError("times must increase (a displacement cannot jump)", field="event.base_inputs.time",
                                 hint="list the times in increasing order, no two equal")
            object.__setattr__(self, "time", tuple(t.tolist()))
            object.__setattr__(self, "displacement", tuple(z.tolist()))
        else:
            for k in ("height", "length", "speed"):
                v = getattr(self, k)
                if not (isinstance(v, (int, float)) and math.isfinite(v) and (v > 0 or (k == "height" and v != 0))):
                    raise ModelError(f"{k} must be a {'non-zero' if k == 'height' else 'positive'} number, got {v!r}",
                                     field=f"event.base_inputs.{k}")
            if not (isinstance(self.start_time, (int, float)) and math.isfinite(self.start_time)
                    and self.start_time >= 0):
                raise ModelError(f"start_time must be >= 0 s, got {self.start_time!r}",
                                 field="event.base_inputs.start_time")
        if abs(float(self.at(0.0))) > 0:
            raise ModelError("the base input must start at 0 displacement (the run starts at the static "
                             "equilibrium)", field="event.base_inputs.displacement",
                             hint="give displacement 0 at time 0")

    @property
    def is_bump(self) -> bool:
        return self.time is None

    def _segments(self):
        ts, zs = np.asarray(self.time), np.asarray(self.displacement)
        return ts, zs

    def at(self, t) -> np.ndarray:
        """m: the displacement at times ``t``."""
        if self.is_bump:
            return bump(t, self.height, self.length, self.speed, self.start_time)[0]
        ts, zs = self._segments()
        return np.interp(np.asarray(t, float), ts, zs)

    def velocity(self, t) -> np.ndarray:
        """m/s at times ``t`` (a table's: right-hand slope)."""
        if self.is_bump:
            return bump(t, self.height, self.length, self.speed, self.start_time)[1]
        ts, zs = self._segments()
        t = np.asarray(t, float)
        if ts.size < 2:
            return np.zeros(t.shape)
        slope = np.diff(zs) / np.diff(ts)
        i = np.searchsorted(ts, t, side="right") - 1
        ok = (i >= 0) & (i < ts.size - 1)
        return np.where(ok, slope[np.clip(i, 0, ts.size - 2)], 0.0)

    def acceleration(self, t) -> np.ndarray:
        """m/s^2 at times ``t`` (a table's: 0 between its times; its velocity jumps are :meth:`jumps`)."""
        if self.is_bump:
            return bump(t, self.height, self.length, self.speed, self.start_time)[2]
        return np.zeros(np.shape(t))

    def breakpoints(self) -> tuple:
        """s: the times where the motion is not smooth (a table's times; a bump's start and end)."""
        if self.is_bump:
            return (self.start_time, self.start_time + self.length / self.speed)
        return self.time

    def jumps(self) -> tuple:
        """((time s, velocity change m/s), ...): a table's velocity jumps at its times."""
        if self.is_bump:
            return ()
        ts = np.asarray(self.time)
        out = []
        for t in ts:
            dv = float(self.velocity(t) - self.velocity(np.nextafter(t, -np.inf))) if t > 0 else float(self.velocity(t))
            if dv != 0:
                out.append((float(t), dv))
        return tuple(out)


@dataclass(frozen=True)
class Event:
    """One transient event.

    name : str
    duration : float, s -- simulated time
    torque : TimeTable -- couple on the engine, N*m, global axes (added to the start case's torque)
    timestep : float or None, s -- None: the command's (1 ms, RK4)
    base : TimeTable or None -- ground displacement, m, global axes
    start_case : str or None -- the input's load case whose constant loads hold throughout
    shape : TorqueShape or None -- the named shape the torque table came from
    run_up : RunUp or None -- the crank speed's ramp of a run-up (its duration the event's)
    base_inputs : tuple of BaseInput -- per-mount base motions (``[[event.base_inputs]]``)
    """

    name: str
    duration: float
    torque: TimeTable
    timestep: Optional[float] = None
    base: Optional[TimeTable] = None
    start_case: Optional[str] = None
    shape: Optional[TorqueShape] = None
    run_up: Optional[RunUp] = None
    base_inputs: tuple = ()

    def __post_init__(self):
        if not isinstance(self.name, str) or not _NAME.fullmatch(self.name):
            raise ModelError(f"event name must be a word (letters, digits, _ or -), got {self.name!r}",
                             field="event.name", hint='e.g. name = "tip-in"')
        object.__setattr__(self, "duration", _positive(self.duration, "event.duration"))
        if self.timestep is not None:
            object.__setattr__(self, "timestep", _positive(self.timestep, "event.timestep"))
            if self.timestep > self.duration:
                raise ModelError(f"timestep {self.timestep:g} s is longer than the duration {self.duration:g} s",
                                 field="event.timestep", hint="use a timestep such as 0.001 s")
        if not isinstance(self.torque, TimeTable):
            raise ModelError("expected a TimeTable", field="event.torque")
        if self.base is not None and not isinstance(self.base, TimeTable):
            raise ModelError("expected a TimeTable or None", field="event.base")
        if self.start_case is not None and (not isinstance(self.start_case, str) or not self.start_case):
            raise ModelError(f"start_case must be a load case name, got {self.start_case!r}", field="event.start_case")
        if self.run_up is not None:
            if not isinstance(self.run_up, RunUp):
                raise ModelError("expected a RunUp or None", field="event.run_up")
            if self.run_up.duration != self.duration:
                raise ModelError(f"the run-up lasts {self.run_up.duration:g} s, the event {self.duration:g} s",
                                 field="event.duration", hint="give the run-up the event's duration")
        object.__setattr__(self, "base_inputs", tuple(self.base_inputs))
        seen = set()
        for i, b in enumerate(self.base_inputs):
            if not isinstance(b, BaseInput):
                raise ModelError("expected a BaseInput", field=f"event.base_inputs[{i}]")
            if b.mount in seen:
                raise ModelError(f"two inputs on mount {b.mount!r}", field=f"event.base_inputs[{i}].mount",
                                 hint="give one input per mount")
            seen.add(b.mount)
        if self.base_inputs and self.run_up is not None:
            raise ModelError("a run-up takes no base inputs", field="event.base_inputs",
                             hint="run the base inputs as their own event")
