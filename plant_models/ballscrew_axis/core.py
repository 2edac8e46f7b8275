r"""Servo-driven ball-screw feed axis: mechanics, friction, drive, encoder, noise, impacts.

No FMI here: the FMU wrapper ``fmu_wrapper.py`` (module ``ballscrew_axis_fmu`` inside the FMU)
and the offline tools call :class:`BallScrewAxis`.  Per-sample code uses plain floats and ``math``.

Physics (eq. 8 of Koike et al. 2014, +position = direction of positive current)
---------------------------------------------------------------------------------
Rigid mode (default)::

    Ma z'' = kf i_act - F_fric(z', z) - F_col - F_cut - F_noise - Mz g
    Ma = Mz + Jz (2 pi / l)^2,   kf = 2 pi Kt / l

Two-mass mode: the motor side (reflected screw inertia ``Ms = Jz (2 pi/l)^2``,
coordinate ``zs = l theta / 2 pi``, carrying the friction) and the stage ``Mz``
are joined by a spring-damper ``kc, cc``; gravity and external forces act on
the stage, the encoder reads the screw angle.  Resonance
``sqrt(kc (1/Ms + 1/Mz))`` with the motor free, ``sqrt(kc/Mz)`` with it locked.

Friction: viscous ``Da z'` plus Coulomb ``(Ca + A_r sin(2 pi z / P_r)) sgn(z')``
(the ripple models ball recirculation / run-out), with Karnopp's stick model:
inside ``|z'| < stick_velocity`` the axis sticks (velocity set to exactly 0)
unless the applied force exceeds ``stiction``; a velocity that would cross zero
within a substep under a force below stiction stops at zero.  No chatter and no
drift through zero velocity.

Drive at the sample time h: jerk-limited S-curve trajectory (or an NC's commands,
``reference_source`` = 1: see below), position P loop
with velocity feed-forward, velocity PI loop on the encoder's backward-difference
velocity with acceleration and gravity feed-forward and anti-windup, current
saturation.  Stop reaction (rising ``stop``): torque braking against the motion
at the current limit (``stop_deceleration`` = 0) or with ``Ma *
stop_deceleration``, gravity compensated, from the drive's next sample, until
the encoder shows no forward count; then the drive holds where the axis
stands with the integrator cleared (so it does not keep pushing into an
obstacle).  A trajectory reference would not do: against an obstacle the stage
stops faster than any braking reference and the velocity loop would keep
pushing.  The current loop is a first-order lag of bandwidth ``current_bandwidth`` integrated exactly within
each substep (the force a substep receives uses the lag's exact average current
over it).  Sample k: the encoder is read at t_k, the controller computes
``current_ref[k]`` from it, and that reference is held over [t_k, t_k+1].

An outside NC and workspace: with ``reference_source`` = 1 the drive follows the inputs
``position_command``, ``velocity_command`` and ``acceleration_command`` instead of the built-in
move; the values held over the step [t_k, t_k+1] are the reference of the drive's sample at
t_k+1 (the NC's interpolator one sample ahead of the drive); sample 0's, at initialization, is
``start_position`` at rest (the program starts at rest where the axis stands, and a host need not
set inputs before initializing).  ``force_external``, a contact force computed outside (a workspace model), acts on
the stage over the step like an impact force and adds to it (``force_collision_true``,
``contact``); an input of 0 changes nothing, bit for bit.  Both are attributes of
:class:`BallScrewAxis` of the same names, which :meth:`BallScrewAxis.step` reads.

Noise: a band-limited random force on the stage (first-order, exact AR(1)
update per sample, seeded), standing for the friction and load fluctuation of
sliding: it fades linearly below ``noise_velocity``, so a parked axis is quiet.

Integration: ``substeps`` semi-implicit Euler substeps per sample (velocity
first, then position: symplectic, so contact springs and the coupling neither
gain nor lose energy artificially).  The default 4 is justified by the
convergence test in ``tests/test_plant.py``.

Tool contact (impact type 6), a cantilever of effective diameter ``de = 0.8 d``::

    bending (side-on):  k = 3 E I / L^3,  F_break = sigma_b pi de^3 / (32 L),   I = pi de^4 / 64
    axial (end-on):     k = E A / L,      F_break = pi^2 E I / (0.7 L)^2 (buckling, fixed-pinned)

After the break the force is zero; with ``second_hit_gap`` > 0 the broken tool
hits again after that further travel, with the same stiffness and strength.
In axial loading the buckled tool carries its buckling load over
``tool_yield_travel`` before it breaks.
"""

from __future__ import annotations

import bisect
import csv
import math
import os
import random
from typing import Any

from .errors import ParameterError, ProfileError, StateError
from .presets import preset_parameters
from .variables import DEFAULTS, IMPACT_TYPES, PARAMETERS

MAX_FEED = 50.0 / 60.0  # m/s, the paper's machine
#: Most data rows of an impact table (the native build keeps the table in its FMU state).
MAX_TABLE_ROWS = 4096
PROFILES_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "profiles")


# ---------------------------------------------------------------- parameters
def validate(values: dict[str, Any]) -> dict[str, Any]:
    """Merge ``values`` over the defaults, convert types and check plausibility.

    Returns
    -------
    dict
        Clean parameter values.

    Raises
    ------
    ParameterError
        Naming the offending parameter.
    """
    unknown = set(values) - set(DEFAULTS)
    if unknown:
        raise ParameterError(f"unknown plant parameter(s): {', '.join(sorted(unknown))}")
    merged = {**DEFAULTS, **values}
    p: dict[str, Any] = {}
    for var in PARAMETERS:
        raw = merged[var.name]
        if var.type == "Real":
            try:
                x = float(raw)
            except (TypeError, ValueError):
                raise ParameterError(f"parameter '{var.name}' must be a number, got {raw!r}") from None
            if not math.isfinite(x):
                raise ParameterError(f"parameter '{var.name}' must be finite, got {x!r}")
            p[var.name] = x
            check_range(var, x)
        elif var.type == "Integer":
            if isinstance(raw, bool) or not float(raw).is_integer():
                raise ParameterError(f"parameter '{var.name}' must be an integer, got {raw!r}")
            p[var.name] = int(raw)
            check_range(var, p[var.name])
        elif var.type == "Boolean":
            p[var.name] = bool(raw)
        else:
            p[var.name] = str(raw)

    def need(cond: bool, name: str, what: str) -> None:
        if not cond:
            raise ParameterError(f"parameter '{name}' = {p[name]!r} {what}")

    for name in ("mass_stage", "screw_inertia", "lead", "torque_constant", "feed_rate", "acceleration",
                 "jerk", "noise_velocity", "position_gain", "velocity_bandwidth", "velocity_integral_time",
                 "current_bandwidth", "current_limit", "sample_time", "noise_bandwidth",
                 "ripple_period", "tool_diameter", "tool_overhang", "tool_modulus", "tool_strength",
                 "coupling_stiffness", "obstacle_stiffness", "spindle_speed"):
        need(p[name] > 0, name, "must be > 0")
    # The non-negative ones (damping, coulomb, dwell_time, ...) have min 0 in the table: refused above.
    need(p["feed_rate"] <= MAX_FEED * (1 + 1e-9), "feed_rate", f"exceeds the machine's 50 m/min ({MAX_FEED:.4f} m/s)")
    need(p["return_feed_rate"] <= MAX_FEED * (1 + 1e-9), "return_feed_rate", "exceeds the machine's 50 m/min")
    need(p["return_feed_rate"] == 0.0 or p["return_feed_rate"] >= 1e-6, "return_feed_rate",
         "must be 0 (the feed rate) or >= 1e-06 m/s")
    need(p["stiction"] >= p["coulomb"], "stiction", f"must be >= coulomb ({p['coulomb']} N)")
    need(p["ripple_amplitude"] < p["coulomb"] or p["coulomb"] == 0 and p["ripple_amplitude"] == 0,
         "ripple_amplitude", "must be below coulomb (friction stays positive)")
    need(0.0 <= p["feedforward"] <= 1.0, "feedforward", "must be within 0..1")
    need(p["impact_type"] in IMPACT_TYPES.values(), "impact_type", f"must be one of {IMPACT_TYPES}")
    need(p["contact_side"] in (-1, 1), "contact_side", "must be +1 or -1")
    need(p["tool_loading"] in (0, 1), "tool_loading", "must be 0 (bending) or 1 (axial)")
    need(p["stop_category"] in (1, 2), "stop_category", "must be 1 (torque off) or 2 (hold position)")
    need(p["noise_bandwidth"] < 0.5 / p["sample_time"], "noise_bandwidth", "must be below the Nyquist frequency")
    need(p["impact_type"] not in (1, 2, 3) or p["impact_duration"] > 0, "impact_duration", "must be > 0")
    need(p["impact_type"] != 3 or 0 < 2 * p["impact_rise"] <= p["impact_duration"], "impact_rise",
         "must be > 0 and at most half of impact_duration")
    need(p["impact_type"] != 5 or p["impact_table"] != "", "impact_table", "must name a CSV file for impact_type 5")
    kf = 2 * math.pi * p["torque_constant"] / p["lead"]
    hold = p["mass_stage"] * abs(p["gravity"]) / kf
    need(hold < p["current_limit"], "current_limit", f"cannot hold the stage against gravity ({hold:.3g} A needed)")
    dt = p["sample_time"] / p["substeps"]
    m_s = p["screw_inertia"] * (2 * math.pi / p["lead"]) ** 2
    if p["two_mass"]:
        w = math.sqrt(p["coupling_stiffness"] * (1 / m_s + 1 / p["mass_stage"]))
        need(w * dt < 0.5, "substeps", f"too few for the coupling resonance {w:.4g} rad/s "
             f"(omega*dt = {w * dt:.3g} must stay < 0.5)")
    if p["impact_type"] == 7:
        m = p["mass_stage"] if p["two_mass"] else p["mass_stage"] + m_s
        w = math.sqrt(p["obstacle_stiffness"] / m)
        need(w * dt < 0.5, "substeps", f"too few for the obstacle contact {w:.4g} rad/s (omega*dt must stay < 0.5)")
    return p


def check_range(var, value) -> None:
    """Raise :class:`ParameterError` if ``value`` is outside the declared range of ``var``.

    The ranges are far beyond any machine; they keep every derived constant,
    the trajectory and the tool formulas finite (the C twin checks the same).
    """
    if var.min is not None and value < var.min:
        raise ParameterError(f"parameter '{var.name}' must be >= {var.min!r}, got {value!r}")
    if var.max is not None and value > var.max:
        raise ParameterError(f"parameter '{var.name}' must be <= {var.max!r}, got {value!r}")


def tool_properties(diameter: float, overhang: float, modulus: float, strength: float,
                    loading: int) -> tuple[float, float]:
    """Stiffness [N/m] and break force [N] of a drill (formulas in the module docstring).

    Parameters
    ----------
    diameter, overhang : float
        Drill diameter d and free length L [m].
    modulus, strength : float
        Young's modulus and bending strength [Pa].
    loading : int
        0 bending (cantilever side load), 1 axial (buckling, fixed-pinned).
    """
    de = 0.8 * diameter
    inertia = math.pi * de ** 4 / 64.0
    if loading == 0:
        return (3.0 * modulus * inertia / overhang ** 3,
                strength * math.pi * de ** 3 / (32.0 * overhang))
    area = math.pi * de ** 2 / 4.0
    return modulus * area / overhang, math.pi ** 2 * modulus * inertia / (0.7 * overhang) ** 2


def load_profile(spec: str, base_dir: str | None = None) -> tuple[list[float], list[float]]:
    """Read a (time [s], force [N]) CSV impact profile.

    ``spec`` is a path, or a bare file name looked up in ``base_dir`` and then in
    the package's ``profiles/`` folder (packed into the FMU's resources).  The
    first row is a header; times must increase strictly.

    Raises
    ------
    ProfileError
        Missing file, bad header, wrong column count, non-numeric or non-finite
        cell, or non-increasing time; the message names the file and line.
    """
    candidates = [spec]
    if not os.path.isabs(spec) and os.path.basename(spec) == spec:
        candidates = ([os.path.join(base_dir, spec)] if base_dir else []) + \
            [os.path.join(PROFILES_DIR, spec), spec]
    path = next((c for c in candidates if os.path.isfile(c)), None)
    if path is None:
        raise ProfileError(f"impact_table: file not found: {spec!r} (looked in: {', '.join(candidates)})")
    times: list[float] = []
    forces: list[float] = []
    with open(path, newline="") as fh:
        rows = csv.reader(fh)
        header = next(rows, None)
        if header is None or len(header) != 2:
            raise ProfileError(f"{path}:1: header must have 2 columns (time [s], force [N]), got {header!r}")
        for line, row in enumerate(rows, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != 2:
                raise ProfileError(f"{path}:{line}: expected 2 columns, got {len(row)}")
            try:
                t, f = float(row[0]), float(row[1])
            except ValueError:
                raise ProfileError(f"{path}:{line}: non-numeric cell in {row!r}") from None
            if not (math.isfinite(t) and math.isfinite(f)):
                raise ProfileError(f"{path}:{line}: non-finite value in {row!r}")
            if times and t <= times[-1]:
                raise ProfileError(f"{path}:{line}: time {t!r} does not increase (previous {times[-1]!r})")
            if len(times) == MAX_TABLE_ROWS:
                raise ProfileError(f"{path}:{line}: more than {MAX_TABLE_ROWS} data rows")
            times.append(t)
            forces.append(f)
    if len(times) < 2:
        raise ProfileError(f"{path}: needs at least 2 data rows, got {len(times)}")
    return times, forces


# ---------------------------------------------------------------- trajectory
def s_curve(distance: float, v_max: float, a_max: float, j_max: float) -> list[tuple[float, float]]:
    """Jerk-limited rest-to-rest move as (duration [s], jerk [m/s3]) segments.

    Seven segments (+j, 0, -j, cruise, -j, 0, +j) for a positive distance; the
    peak velocity is lowered (bisection) when the move is too short to reach
    ``v_max``, the peak acceleration when ``v_max`` is reached before ``a_max``.
    """
    if distance <= 0.0:
        return []

    def accel_phase(v: float) -> tuple[float, float]:
        if v * j_max >= a_max * a_max:
            tj = a_max / j_max
            return tj, v / a_max - tj  # jerk time, constant-acceleration time
        return math.sqrt(v / j_max), 0.0

    def accel_time(v: float) -> float:
        tj, ta = accel_phase(v)
        return 2 * tj + ta

    v = v_max
    if v * accel_time(v) > distance:  # accel + decel distance = v * T_acc
        lo, hi = 0.0, v_max
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if mid * accel_time(mid) > distance:
                hi = mid
            else:
                lo = mid
        v = lo
        if v <= 0.0:
            raise ParameterError(f"a move of {distance!r} m is too short for the jerk limit {j_max!r} m/s3 "
                                 "(parameters 'end_position', 'jerk')")
    tj, ta = accel_phase(v)
    cruise = (distance - v * accel_time(v)) / v
    return [(tj, j_max), (ta, 0.0), (tj, -j_max), (max(cruise, 0.0), 0.0),
            (tj, -j_max), (ta, 0.0), (tj, j_max)]


class _Profile:
    """Piecewise-cubic position profile from jerk segments, evaluated in closed form."""

    def __init__(self, segments: list[tuple[float, float]], p0: float, direction: float) -> None:
        self.t = [0.0]
        self.state = []  # (p, v, a, j) at each segment start
        p, v, a = p0, 0.0, 0.0
        for dur, j in segments:
            j *= direction
            self.state.append((p, v, a, j))
            p += v * dur + a * dur * dur / 2 + j * dur ** 3 / 6
            v += a * dur + j * dur * dur / 2
            a += j * dur
            self.t.append(self.t[-1] + dur)
        self.end_position = p
        self.duration = self.t[-1]

    def at(self, tau: float) -> tuple[float, float, float]:
        if tau >= self.duration or not self.state:
            return self.end_position, 0.0, 0.0
        k = bisect.bisect_right(self.t, tau) - 1
        p, v, a, j = self.state[k]
        s = tau - self.t[k]
        return (p + v * s + a * s * s / 2 + j * s ** 3 / 6, v + a * s + j * s * s / 2, a + j * s)


# ---------------------------------------------------------------- the plant
_STATE_FLOATS = ("z", "v", "zs", "vs", "i_act", "i_ref", "integ", "pos_prev", "noise", "pen_ref",
                 "pen_break", "offset", "stop_t", "stop_direction", "hold_position",
                 "current_ref", "position", "position_true", "velocity_true", "force_collision_true",
                 "force_cutting_true", "current_actual", "position_reference", "start_time")
_STATE_OTHER = ("n", "phase", "hits", "broken", "stop_prev", "stopping", "contact", "stopped")


class BallScrewAxis:
    """Servo-driven ball-screw feed axis (see the module docstring for the physics).

    Parameters
    ----------
    preset : str, optional
        An axis preset of :data:`ballscrew_axis.presets.AXES` (``"x"``, ``"z"``).
    impact : str, optional
        An impact preset of :data:`ballscrew_axis.presets.IMPACTS`.
    profile_dir : str, optional
        Folder where a bare ``impact_table`` file name is looked up first.
    **parameters
        Any parameter of the variable table; overrides the presets.

    Raises
    ------
    ParameterError, ProfileError
    """

    def __init__(self, preset: str | None = None, impact: str | None = None,
                 profile_dir: str | None = None, **parameters: Any) -> None:
        self.p = p = validate({**preset_parameters(preset, impact), **parameters})
        self.kf = 2 * math.pi * p["torque_constant"] / p["lead"]
        self.mass_screw = p["screw_inertia"] * (2 * math.pi / p["lead"]) ** 2
        self.mass_stage = p["mass_stage"]
        self.mass_total = self.mass_stage + self.mass_screw
        self.h = p["sample_time"]
        self.dt = self.h / p["substeps"]
        self.tool_stiffness, self.tool_break_force = tool_properties(
            p["tool_diameter"], p["tool_overhang"], p["tool_modulus"], p["tool_strength"], p["tool_loading"])
        self.table = load_profile(p["impact_table"], profile_dir) if p["impact_type"] == 5 else None
        distance = p["end_position"] - p["start_position"]
        segs = s_curve(abs(distance), p["feed_rate"], p["acceleration"], p["jerk"])
        back = s_curve(abs(distance), p["return_feed_rate"] or p["feed_rate"], p["acceleration"], p["jerk"])
        direction = 1.0 if distance >= 0 else -1.0
        self._fwd = _Profile(segs, p["start_position"], direction)
        self._back = _Profile(back, p["end_position"], -direction)
        self.counts_per_meter = (1 << p["encoder_bits"]) / p["lead"]
        self.kp_v = self.mass_total * p["velocity_bandwidth"]
        self.ki_v = self.kp_v / p["velocity_integral_time"]
        self.force_gravity = p["mass_stage"] * p["gravity"]
        self.stop_enabled = p["stop_enabled"]
        # Braking current: Ma * stop_deceleration, or the current limit (0 or beyond it);
        # friction adds to it, so the unobstructed deceleration is at least that.
        a_stop = p["stop_deceleration"]
        limit = p["current_limit"] - abs(self.force_gravity) / self.kf
        self.stop_current = limit if a_stop == 0 else min(limit, self.mass_total * a_stop / self.kf)
        self.stop_deceleration = self.stop_current * self.kf / self.mass_total
        self.noise_a = math.exp(-2 * math.pi * p["noise_bandwidth"] * self.h)
        self.noise_b = p["noise_force_std"] * math.sqrt(1 - self.noise_a ** 2)
        # Current lag over a substep, exact: decay factor, and the factor of the
        # substep average (the force impulse a substep receives).
        wdt = p["current_bandwidth"] * self.dt
        self.lag = math.exp(-wdt)
        self.lag_avg = -math.expm1(-wdt) / wdt
        self.f_tooth = p["spindle_speed"] / 60.0 * p["teeth"]
        self.rng = random.Random()
        self._damping_rate = p["damping_rate"]
        # The inputs of an outside NC and workspace (reference_source = 1; force_external always), held
        # over each step: the FMU sets them from its inputs; their start values are the table's.
        self.position_command = self.velocity_command = self.acceleration_command = 0.0
        self.force_external = 0.0
        # Constants of the substep loop, unpacked once per step.
        self._consts = (p["substeps"], self.dt, self.lag, self.lag_avg, self.kf, p["damping"], p["coulomb"],
                        p["stiction"],
                        p["stick_velocity"], p["ripple_amplitude"], 2.0 * math.pi / p["ripple_period"],
                        p["impact_type"] != 0, p["cutting_mean"] != 0.0 or p["cutting_amplitude"] != 0.0,
                        p["two_mass"], self.mass_total, self.mass_stage, self.mass_screw,
                        p["coupling_stiffness"], p["coupling_damping"], p["noise_velocity"])
        self.reset()

    # ------------------------------------------------------------- trajectory
    def reference(self, t: float) -> tuple[float, float, float]:
        """Position [m], velocity [m/s], acceleration [m/s2] references at time ``t``.

        With ``reference_source`` = 1, the commands held (``t`` is not used); after a stop, the
        position the axis holds.
        """
        if self.stopped:
            return self.hold_position, 0.0, 0.0
        p = self.p
        if p["reference_source"] == 1:
            if self.n == 0:  # sample 0: at rest at the start, whatever a host set before initialization
                return p["start_position"], 0.0, 0.0
            return self.position_command, self.velocity_command, self.acceleration_command
        tau = t - self.start_time - p["move_start"]
        if tau <= 0.0:
            return p["start_position"], 0.0, 0.0
        if not p["reciprocate"]:
            return self._fwd.at(tau)
        out = self._fwd.duration + p["dwell_time"]
        tau = math.fmod(tau, out + self._back.duration + p["dwell_time"])
        return self._fwd.at(tau) if tau < out else self._back.at(tau - out)

    # ------------------------------------------------------------- lifecycle
    def reset(self, start_time: float = 0.0) -> None:
        """Axis at rest at ``start_position``, drive holding it; outputs valid for ``start_time``."""
        p = self.p
        self.start_time = float(start_time)
        self.n = 0
        self.rng.seed(p["seed"])
        z0 = p["start_position"]
        self.z = self.zs = z0
        self.v = self.vs = 0.0
        self.noise = 0.0
        self.phase = 0
        self.hits = 1
        self.pen_ref = self.pen_break = self.offset = 0.0
        self.broken = self.stop_prev = self.stopping = self.contact = self.stopped = False
        self.stop_t = self.hold_position = self.stop_direction = 0.0
        self.integ = 0.0
        self.position = self._encoder(self.zs)
        self.pos_prev = self.position
        self.i_ref = self._control(self.start_time)
        self.i_act = self.i_ref  # current loop settled at the holding current
        self._outputs(0.0, 0.0)

    def _encoder(self, zs: float) -> float:
        return math.floor(zs * self.counts_per_meter) / self.counts_per_meter

    def _control(self, t: float) -> float:
        """Cascade controller at a sample: encoder position -> saturated current reference."""
        p = self.p
        pos = self.position
        v_meas = (pos - self.pos_prev) / self.h
        if self.stopping and not self.stopped:
            if v_meas * self.stop_direction > 0.0:
                # Torque braking against the motion; gravity stays compensated.
                self.position_reference = pos
                return -self.stop_direction * self.stop_current + self.force_gravity / self.kf
            # No forward encoder count in the last sample: braked to rest.
            self.stopped = True
            self.hold_position = pos
            self.integ = 0.0
        if self.stopped and p["stop_category"] == 1:
            self.position_reference = pos
            return self.force_gravity / self.kf  # torque off; gravity held (the brake's job)
        p_ref, v_ref, a_ref = self.reference(t)
        self.position_reference = p_ref
        ff = p["feedforward"]
        e_v = p["position_gain"] * (p_ref - pos) + ff * v_ref - v_meas
        force = self.kp_v * e_v + self.integ + ff * self.mass_total * a_ref + self.force_gravity
        i = force / self.kf
        lim = p["current_limit"]
        if i > lim:
            i = lim
            if e_v < 0.0:
                self.integ += self.ki_v * e_v * self.h
        elif i < -lim:
            i = -lim
            if e_v > 0.0:
                self.integ += self.ki_v * e_v * self.h
        else:
            self.integ += self.ki_v * e_v * self.h  # anti-windup: no integration into saturation
        return i

    def _outputs(self, f_col: float, f_cut: float) -> None:
        self.current_ref = self.i_ref
        self.position_true = self.z
        self.velocity_true = self.v
        self.force_collision_true = f_col
        self.force_cutting_true = f_cut
        self.current_actual = self.i_act

    # ------------------------------------------------------------- external forces
    def _impact(self, t: float, z: float, v: float) -> float:
        """Impact force [N] on the stage (positive against +position motion)."""
        p = self.p
        kind = p["impact_type"]
        if kind == 0:
            return 0.0
        if kind <= 4:
            tau = t - p["impact_onset"]
            if tau < 0.0:
                return 0.0
            peak, dur = p["impact_peak"], p["impact_duration"]
            if kind == 4:
                return peak
            if tau > dur:
                return 0.0
            if kind == 1:
                return peak * math.sin(math.pi * tau / dur)
            if kind == 2:
                return peak * (1.0 - abs(2.0 * tau / dur - 1.0))
            rise = p["impact_rise"]
            return peak * min(1.0, tau / rise, (dur - tau) / rise)
        if kind == 5:
            times, forces = self.table
            tau = t - p["impact_onset"]
            if tau < times[0] or tau > times[-1]:
                return 0.0
            k = min(bisect.bisect_right(times, tau) - 1, len(times) - 2)
            w = (tau - times[k]) / (times[k + 1] - times[k])
            return forces[k] + w * (forces[k + 1] - forces[k])
        side = p["contact_side"]
        pen = side * (z - p["contact_position"])
        if kind == 7:
            if pen <= 0.0:
                return 0.0
            f = p["obstacle_stiffness"] * pen + p["obstacle_damping"] * side * v
            return side * f if f > 0.0 else 0.0
        return side * self._tool(pen)

    def _tool(self, pen: float) -> float:
        """Tool contact force magnitude at penetration ``pen`` [m]; advances the break state."""
        k, f_break = self.tool_stiffness, self.tool_break_force
        if self.phase == 0:  # intact (first or second hit)
            f = k * (pen - self.offset)
            if f <= 0.0:
                return 0.0
            if f < f_break:
                return f
            if self.p["tool_loading"] == 1 and self.p["tool_yield_travel"] > 0.0:
                self.phase, self.pen_ref = 1, pen
            else:
                self.phase, self.pen_break, self.broken = 2, pen, True
            return f_break
        if self.phase == 1:  # buckled: carries the buckling load, unloads elastically
            if pen - self.pen_ref >= self.p["tool_yield_travel"]:
                self.phase, self.pen_break, self.broken = 2, pen, True
                return 0.0
            f = f_break - k * (self.pen_ref - pen) if pen < self.pen_ref else f_break
            return f if f > 0.0 else 0.0
        if self.phase == 2:  # broken: maybe the broken tool hits again
            gap = self.p["second_hit_gap"]
            if gap > 0.0 and self.hits < 2 and pen >= self.pen_break + gap:
                self.phase, self.hits, self.offset = 0, 2, self.pen_break + gap
                return self._tool(pen)
        return 0.0

    def _cutting(self, t: float) -> float:
        p = self.p
        if not (p["cutting_start"] <= t < p["cutting_end"]):
            return 0.0
        w = 2.0 * math.pi * self.f_tooth * (t - p["cutting_start"])
        return p["cutting_mean"] + p["cutting_amplitude"] * (math.sin(w) + math.sin(2 * w) / 2 + math.sin(3 * w) / 3)

    # ------------------------------------------------------------- one sample
    def step(self, stop: bool = False) -> None:
        """Advance one sample, t_k -> t_k+1; then the outputs belong to t_k+1.

        Parameters
        ----------
        stop : bool
            The stop input at t_k; its rising edge starts braking at t_k.

        The NC's commands and the external force are the attributes ``position_command``,
        ``velocity_command``, ``acceleration_command`` and ``force_external`` (held over the step).
        """
        n = self.n
        h = self.h
        t_k = self.start_time + n * h
        stop = stop and self.stop_enabled
        if stop and not self.stop_prev and not self.stopping:
            v_meas = (self.position - self.pos_prev) / h
            self.stopping, self.stop_t = True, t_k
            self.stop_direction = 1.0 if v_meas > 0.0 else -1.0 if v_meas < 0.0 else 0.0
            if self.stop_direction == 0.0:  # already at rest: hold at once
                self.stopped, self.hold_position, self.integ = True, self.position, 0.0
            # current_ref[k] is published and paired with position[k]: the drive
            # brakes from its next sample, k+1, like a real servo.
        self.stop_prev = bool(stop)
        self.noise = self.noise_a * self.noise + self.noise_b * self.rng.gauss(0.0, 1.0)

        (S, dt, lag, lag_avg, kf, damping, coulomb, stiction, v_band, ripple_a, ripple_k, impact_on,
         cut_on, two_mass, m_total, m_stage, m_screw, kc, cc, v_noise) = self._consts
        # Da(t) = damping + damping_rate * (n h), held at 0 from below (the drift of the viscous friction)
        damping = damping + self._damping_rate * (n * h)
        if not damping > 0.0:
            damping = 0.0
        i_ref = self.i_ref
        # The random force is friction fluctuation of sliding: it fades out below v_noise.
        speed = abs(self.v)
        f_const = (self.noise if speed >= v_noise else self.noise * speed / v_noise) + self.force_gravity
        z, v, zs, vs, i_act = self.z, self.v, self.zs, self.vs, self.i_act
        f_col = f_cut = 0.0
        f_ext = self.force_external
        ext_on = f_ext != 0.0
        t_sub = self.start_time + n * S * dt
        for j in range(S):
            di = i_act - i_ref
            i_mean = i_ref + di * lag_avg
            i_act = i_ref + di * lag
            if impact_on or cut_on or ext_on:
                t = t_sub + j * dt
                f_col = self._impact(t, z, v) if impact_on else 0.0
                if ext_on:
                    f_col = f_col + f_ext  # F_col = F_impact + F_ext: the workspace's contact adds
                if cut_on:
                    f_cut = self._cutting(t)
                f_load = f_col + f_cut + f_const
            else:
                f_load = f_const
            if two_mass:
                f_c = kc * (zs - z) + cc * (vs - v)
                vs = _friction_step(vs, kf * i_mean - f_c, m_screw, dt, damping, coulomb, stiction, v_band,
                                    ripple_a * math.sin(ripple_k * zs) if ripple_a else 0.0)
                v += (f_c - f_load) / m_stage * dt
                zs += vs * dt
                z += v * dt
            else:
                v = _friction_step(v, kf * i_mean - f_load, m_total, dt, damping, coulomb, stiction, v_band,
                                   ripple_a * math.sin(ripple_k * z) if ripple_a else 0.0)
                z += v * dt
        if not two_mass:
            zs, vs = z, v
        # Truth outputs belong to t_k+1, like the positions: forces at the final state.
        t_next = self.start_time + (n + 1) * h
        f_col = self._impact(t_next, z, v) if impact_on else 0.0
        if ext_on:
            f_col = f_col + f_ext
        f_cut = self._cutting(t_next) if cut_on else 0.0
        self.z, self.v, self.zs, self.vs, self.i_act = z, v, zs, vs, i_act
        self.contact = f_col != 0.0
        self.n = n + 1
        # Sample k+1: encoder, then the controller's reference for [t_k+1, t_k+2].
        self.pos_prev = self.position
        self.position = self._encoder(zs)
        self.i_ref = self._control(self.start_time + (n + 1) * h)
        self._outputs(f_col, f_cut)

    @property
    def time(self) -> float:
        """Time of the current outputs [s]: ``start_time + n * h``."""
        return self.start_time + self.n * self.h

    # ------------------------------------------------------------- state
    def get_state(self) -> dict[str, Any]:
        """Full internal state as plain Python values (JSON-serializable)."""
        state = {k: getattr(self, k) for k in _STATE_FLOATS + _STATE_OTHER}
        version, internal, gauss_next = self.rng.getstate()
        state["rng"] = [version, list(internal), gauss_next]
        return state

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state`.

        A state is input (a host's checkpoint file): every field is checked against what the
        plant produces, in the order and with the messages of the C twin's restore check.

        Raises
        ------
        StateError
            Naming the first field that is not one a run produces; the plant is unchanged.
        """
        missing = set(_STATE_FLOATS + _STATE_OTHER + ("rng",)) - set(state)
        if missing:
            raise StateError(f"plant state lacks {', '.join(sorted(missing))}")
        label = "plant state"

        def within(field, x, lo, hi):
            if isinstance(x, float) and x.is_integer():
                x = int(x)
            if not isinstance(x, int):
                raise StateError(f"{label}: {field} = {x!r} is not an integer")
            if not lo <= x <= hi:
                raise StateError(f"{label}: {field} = {int(x)} is outside [{lo}, {hi}]")
            return int(x)

        def finite(field, x):
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise StateError(f"{label}: {field} = {x!r} is not a number")
            if not math.isfinite(x):
                raise StateError(f"{label}: {field} = {float(x)!r} is not finite")
            return float(x)

        # n first: the sample counter bounds the run (model.h DOB_MAX_SAMPLE_INDEX)
        ints = {"n": within("n", state["n"], 0, 1 << 53)}
        floats = {k: finite(k, state[k]) for k in _STATE_FLOATS}
        if floats["stop_direction"] not in (-1.0, 0.0, 1.0):
            raise StateError(f"{label}: stop_direction = {floats['stop_direction']!r} is not -1, 0 or 1")
        # _tool's phases: intact, buckled, broken; a broken tool's second hit
        ints["phase"], ints["hits"] = within("phase", state["phase"], 0, 2), within("hits", state["hits"], 1, 2)
        flags = {k: bool(within(k, state[k], 0, 1)) for k in ("broken", "stop_prev", "stopping", "contact", "stopped")}
        # random.getstate(): (3, 624 words and MT19937's position 0..624, gauss()'s cached value or None)
        try:
            version, internal, gauss_next = state["rng"]
            internal = tuple(internal)
        except (TypeError, ValueError):
            raise StateError(f"{label}: rng is not (version, internal state, gauss_next)") from None
        within("rng.version", version, 3, 3)
        if len(internal) != 625:
            raise StateError(f"{label}: rng has {len(internal)} internal values, not 625")
        words = tuple(within(f"rng.mt[{i}]", w, 0, 0xFFFFFFFF) for i, w in enumerate(internal[:624]))
        index = within("rng.index", internal[624], 0, 624)
        if gauss_next is not None:
            gauss_next = finite("rng.gauss_next", gauss_next)
        # all checked: now the plant changes
        for k, x in {**floats, **ints, **flags}.items():
            setattr(self, k, x)
        self.rng.setstate((3, words + (index,), gauss_next))

    # ------------------------------------------------------------- offline
    OUTPUTS = ("current_ref", "position", "position_true", "velocity_true", "force_collision_true",
               "force_cutting_true", "current_actual", "position_reference", "contact", "tool_broken", "stopped",
               "cutting")

    @property
    def cutting(self) -> bool:
        """The NC's cutting signal: a cutting load is configured and its window holds the current time."""
        p = self.p
        return (p["cutting_mean"] != 0.0 or p["cutting_amplitude"] != 0.0) and \
            p["cutting_start"] <= self.time < p["cutting_end"]

    @property
    def tool_broken(self) -> bool:
        """The tool has broken."""
        return self.broken

    INPUTS = ("position_command", "velocity_command", "acceleration_command", "force_external")

    def simulate(self, n: int, stop=None, inputs=None) -> dict[str, Any]:
        """Run ``n`` samples from the current state; returns numpy arrays per output.

        Row 0 holds the outputs before the first step (time of the current state),
        row k those after k steps: ``n + 1`` rows in all.

        Parameters
        ----------
        n : int
            Samples to run.
        stop : array_like of bool, shape (n,), optional
            The stop input of each step.
        inputs : mapping of str to array_like, shape (n,), optional
            Values of the Real inputs (:attr:`INPUTS`) held over each step; an input not given
            keeps its value.  (Row 0 is the state's: set the inputs before :meth:`reset` for it.)
        """
        import numpy as np

        names = ("time",) + self.OUTPUTS
        given = {}
        for name, values in (inputs or {}).items():
            if name not in self.INPUTS:
                raise ValueError(f"{name!r} is not an input of the plant ({', '.join(self.INPUTS)})")
            given[name] = [float(x) for x in values]
            if len(given[name]) < n:
                raise ValueError(f"input {name!r} has {len(given[name])} values for {n} steps")
        rows = [tuple(getattr(self, k) for k in names)]
        for k in range(n):
            for name, values in given.items():
                setattr(self, name, values[k])
            self.step(bool(stop[k]) if stop is not None else False)
            rows.append(tuple(getattr(self, k2) for k2 in names))
        cols = list(zip(*rows))
        return {name: np.array(col) for name, col in zip(names, cols)}


def _friction_step(v: float, f_applied: float, mass: float, dt: float, damping: float, coulomb: float,
                   stiction: float, v_band: float, ripple: float) -> float:
    """One semi-implicit velocity update with Karnopp friction; returns the new velocity."""
    if -v_band < v < v_band:
        if -stiction <= f_applied <= stiction:
            return 0.0  # stick
        f_c = coulomb + ripple
        a = (f_applied - (f_c if f_applied > 0.0 else -f_c) - damping * v) / mass
        return v + a * dt
    f_c = coulomb + ripple
    a = (f_applied - (f_c if v > 0.0 else -f_c) - damping * v) / mass
    v_new = v + a * dt
    if (v_new > 0.0) != (v > 0.0) and -stiction <= f_applied <= stiction:
        return 0.0  # friction alone would carry it through zero: it stops
    return v_new
