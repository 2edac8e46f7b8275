r"""The machine's workspace: the tool and the holder against the workpiece, the fixture and the table.

No FMI here: the FMU wrapper ``fmu_wrapper.py`` (module ``machine_workspace_fmu`` inside the FMU)
and the machine bench call :class:`Workspace`; the C twin ``core.c`` computes the same, bit for bit.

Geometry (machine coordinates [m]).  The inputs are the spindle's gauge point ``g = (x, y, z)``
(the three axes' true positions) and its velocity.  The tool is a cantilever of length ``L``
below it, its tip at ``g - (0, 0, L)``; the holder (spindle nose) is the box ``[x - r, x + r] x
[y - r, y + r] x [z, z + H]``.  The bodies are axis-aligned boxes, looked at in the order
workpiece, fixture, table; the workpiece is stock, which a turning tool cuts.

The tool (the first body whose box holds its tip, strictly inside):

- cutting (spindle turning, the tip in the workpiece): a resistance to the motion into the
  material, the specific cutting force ``k_c`` times the engaged depth times the feed per
  revolution ``f = v 60 / S``: across, ``F = -k_c a_p (60 / S) v`` with ``a_p`` the depth under
  the workpiece's top; down, ``F_z = k_c (d / 2) (60 / S) (-v_z)`` (plunging; up, nothing: the
  hole is cut).  Dwelling costs nothing.  The workpiece remembers the deepest cut (its floor):
  a tip above it is in its own cut; a path cut across before is not remembered.
- touching (spindle stopped, or a body that is never cut): the plant's tool model along the
  normal of the face the tip came in by (the box face nearest it at the first sample of the touch,
  kept while the touch lasts; the workpiece's top is its cut floor), at the penetration ``p``
  beyond it: end-on (the top
  face) ``k = E A / L_o`` up to the buckling load ``pi^2 E I / (0.7 L_o)^2``, then that load over
  ``tool_yield_travel`` and broken; side-on ``k = 3 E I / L_o^3`` up to ``sigma pi d_e^3 / (32
  L_o)``, then broken (``d_e = 0.8 d``, ``I = pi d_e^4 / 64``, ``L_o`` the overhang).
- a cutting force beyond what the tool carries breaks it: side-on across, the buckling load down, or
  the torque ``F d / 2`` beyond the torsional strength ``(sigma / sqrt 3) pi d_e^3 / 16``; the force
  is then scaled to the first limit reached, that sample, and the tool is gone.

The holder against every body: the boxes' overlap on each axis; where all three overlap, the
force acts along the axis of the least overlap, away from the body, ``k_h p + c_h p'`` (not
below 0; ``p'`` the closing speed).  A broken tool leaves the holder.

The tool in the spindle is the input ``tool``: 0 the one of ``tool_length`` and ``tool_diameter``, 1 to
8 the magazine's ``tool_N_length`` and ``tool_N_diameter`` (the NC's tool output, which its ``T M6``
changes).  A change takes effect at the step that holds it: the new tool is intact unless it broke
while in the spindle before (the magazine remembers which did), and a touch starts anew.

The forces on the axes are the force on the spindle, with the sign of ``BallScrewAxis``'s
``force_external``: positive against +position motion.  Timing: a step computes the force from
the inputs held over it; the outputs are the step's end's, which the drives apply over the next
step (one sample of position-to-force delay: the explicit coupling of a co-simulation).
"""

from __future__ import annotations

import math
from typing import Any

from .variables import BODIES, DEFAULTS, MAX_TOOLS, PARAMETERS


class ParameterError(ValueError):
    """A parameter value is impossible; the message names the parameter."""


class StateError(ValueError):
    """A state given to :meth:`Workspace.set_state` is not one the workspace produces; names the field."""


def validate(values: dict[str, Any]) -> dict[str, Any]:
    """Merge ``values`` over the defaults and check them; :class:`ParameterError` names the parameter."""
    unknown = set(values) - set(DEFAULTS)
    if unknown:
        raise ParameterError(f"unknown workspace parameter(s): {', '.join(sorted(unknown))}")
    merged = {**DEFAULTS, **values}
    p: dict[str, Any] = {}
    for var in PARAMETERS:
        raw = merged[var.name]
        try:
            x = float(raw)
        except (TypeError, ValueError):
            raise ParameterError(f"parameter '{var.name}' must be a number, got {raw!r}") from None
        if not math.isfinite(x):
            raise ParameterError(f"parameter '{var.name}' must be finite, got {x!r}")
        if var.min is not None and x < var.min:
            raise ParameterError(f"parameter '{var.name}' must be >= {var.min!r}, got {x!r}")
        if var.max is not None and x > var.max:
            raise ParameterError(f"parameter '{var.name}' must be <= {var.max!r}, got {x!r}")
        p[var.name] = x
    for body, _, _ in BODIES:
        for axis in "xyz":
            if not p[f"{body}_{axis}_min"] < p[f"{body}_{axis}_max"]:
                raise ParameterError(f"parameter '{body}_{axis}_max' must be > {body}_{axis}_min")
    return p


def tool_constants(p: dict[str, Any], length: float, diameter: float) -> tuple[float, ...]:
    """A tool's (length, diameter, k_side, f_side, k_end, f_end, f_torque) with the shared overhang,
    modulus and strength."""
    de = 0.8 * diameter
    inertia = math.pi * de ** 4 / 64.0
    lo = p["tool_overhang"]
    # side-on: k = 3 E I / L^3, F = sigma pi de^3 / (32 L);  end-on: k = E A / L, F = pi^2 E I / (0.7 L)^2
    k_side = 3.0 * p["tool_modulus"] * inertia / lo ** 3
    f_side = p["tool_strength"] * math.pi * de ** 3 / (32.0 * lo)
    k_end = p["tool_modulus"] * (math.pi * de ** 2 / 4.0) / lo
    f_end = math.pi ** 2 * p["tool_modulus"] * inertia / (0.7 * lo) ** 2
    # torsion: T = F d / 2 up to (sigma / sqrt 3) pi de^3 / 16
    f_torque = p["tool_strength"] / math.sqrt(3.0) * math.pi * de ** 3 / 16.0 / (diameter / 2.0)
    return length, diameter, k_side, f_side, k_end, f_end, f_torque


class Workspace:
    """The tool and the holder against the machine's bodies (the module docstring has the model).

    Parameters
    ----------
    **parameters
        Any parameter of the variable table.

    Raises
    ------
    ParameterError
    """

    OUTPUTS = ("force_x", "force_y", "force_z", "force_peak", "tool_tip_z", "contact", "cutting", "holder_contact",
               "tool_broken", "body")
    INPUTS = ("position_x", "position_y", "position_z", "velocity_x", "velocity_y", "velocity_z", "spindle_speed",
              "tool")

    def __init__(self, **parameters: Any) -> None:
        self.p = p = validate(parameters)
        self.h = p["sample_time"]
        # each tool's length, diameter and constants: 0 the tool parameters, 1.. the magazine's
        self.tools = [tool_constants(p, p["tool_length"], p["tool_diameter"])] + [
            tool_constants(p, p[f"tool_{k}_length"], p[f"tool_{k}_diameter"]) for k in range(1, MAX_TOOLS + 1)]
        self.boxes = [tuple(p[f"{body}_{axis}_{end}"] for axis in "xyz" for end in ("min", "max"))
                      for body, _, _ in BODIES]
        for name in self.INPUTS:
            setattr(self, name, 0 if name == "tool" else 0.3 if name == "position_z" else 0.0)
        self.reset()

    def _use(self, tool: int) -> None:
        """The constants of ``tool`` in force (length, diameter, the touch's and the break's)."""
        (self.tool_length, self.tool_diameter, self.k_side, self.f_side, self.k_end, self.f_end,
         self.f_torque) = self.tools[tool]
        self.active = tool

    def reset(self, start_time: float = 0.0) -> None:
        """Intact tools, no contact seen; the outputs are those of the inputs as they are."""
        self.start_time = float(start_time)
        self.n = 0
        self.phase = 0
        self.pen_ref = 0.0
        self.force_peak = 0.0
        self.broken = 0  # the tools that broke in the spindle, a bit each (tool k: 1 << k)
        self.cut_floor = self.boxes[0][5]  # nothing cut: the floor is the workpiece's top
        self.entry_face, self.entry_body = -1, 0  # the face a touch came in by, and its body (none)
        self._use(0)
        self._contact()

    def _change(self, tool: int) -> None:
        """A tool change: the tool leaving keeps its state in the magazine; the new one comes as it was
        left (intact, or broken), and a touch starts anew."""
        if self.phase == 2:
            self.broken |= 1 << self.active
        self._use(tool)
        self.phase = 2 if self.broken >> tool & 1 else 0
        self.pen_ref = 0.0
        self.entry_face, self.entry_body = -1, 0

    # ------------------------------------------------------------- the model
    def _tool(self, pen: float, end_on: bool) -> float:
        """The touching tool's force magnitude at penetration ``pen``; advances its break state."""
        k, f_break = (self.k_end, self.f_end) if end_on else (self.k_side, self.f_side)
        if self.phase == 0:
            f = k * pen
            if f < f_break:
                return f
            if end_on and self.p["tool_yield_travel"] > 0.0:
                self.phase, self.pen_ref = 1, pen
            else:
                self.phase = 2
            return f_break
        if self.phase == 1:  # buckled: carries the buckling load, unloads elastically
            if pen - self.pen_ref >= self.p["tool_yield_travel"]:
                self.phase = 2
                return 0.0
            f = f_break - k * (self.pen_ref - pen) if pen < self.pen_ref else f_break
            return f if f > 0.0 else 0.0
        return 0.0

    def _contact(self) -> None:
        """The force of the inputs as they are into the outputs."""
        p = self.p
        if self.tool != self.active:
            self._change(int(self.tool))
        gx, gy, gz = self.position_x, self.position_y, self.position_z
        vx, vy, vz = self.velocity_x, self.velocity_y, self.velocity_z
        tz = gz - self.tool_length
        fx = fy = fz = 0.0
        body = 0
        holder = cutting = False
        touching = False
        if self.phase != 2:
            for index, box in enumerate(self.boxes):
                x0, x1, y0, y1, z0, z1 = box
                if not (x0 < gx < x1 and y0 < gy < y1 and z0 < tz < z1):
                    continue
                speed = self.spindle_speed
                cut = BODIES[index][2]
                if speed > 0.0 and cut:
                    # cutting: k_c h (60 / S) v against the motion into the material; the floor follows
                    body = BODIES[index][1]
                    cutting = True
                    if tz < self.cut_floor:
                        self.cut_floor = tz
                    per_rev = 60.0 / speed
                    c_side = p["cutting_coefficient"] * (z1 - tz) * per_rev
                    fx = -c_side * vx
                    fy = -c_side * vy
                    fz = p["cutting_coefficient"] * (self.tool_diameter / 2.0) * per_rev * -vz if vz < 0.0 else 0.0
                    side = math.sqrt(fx * fx + fy * fy)
                    total = math.sqrt(side * side + fz * fz)
                    # beyond what the tool carries: it breaks, carrying the first limit reached this sample
                    scale = 1.0
                    if side >= self.f_side:
                        scale = self.f_side / side
                    if fz >= self.f_end and self.f_end / fz < scale:
                        scale = self.f_end / fz
                    if total >= self.f_torque and self.f_torque / total < scale:
                        scale = self.f_torque / total
                    if side >= self.f_side or fz >= self.f_end or total >= self.f_torque:
                        fx, fy, fz = fx * scale, fy * scale, fz * scale
                        self.phase = 2
                else:
                    # touching: along the normal of the nearest face (the workpiece's top: its cut floor)
                    top = self.cut_floor if cut else z1
                    if not tz < top:
                        continue  # the tip in its own cut
                    body = BODIES[index][1]
                    touching = True
                    depths = (gx - x0, x1 - gx, gy - y0, y1 - gy, tz - z0, top - tz)
                    if self.entry_body != body:  # a new touch: the face it comes in by
                        self.entry_face = min(range(6), key=depths.__getitem__)
                        self.entry_body = body
                    face = self.entry_face
                    f = self._tool(depths[face], face == 5)
                    sign = 1.0 if face % 2 else -1.0
                    if face < 2:
                        fx = sign * f
                    elif face < 4:
                        fy = sign * f
                    else:
                        fz = sign * f
                break
        if not touching:
            self.entry_face, self.entry_body = -1, 0
        for index, box in enumerate(self.boxes):
            x0, x1, y0, y1, z0, z1 = box
            r = p["holder_radius"]
            ox = min(gx + r, x1) - max(gx - r, x0)
            oy = min(gy + r, y1) - max(gy - r, y0)
            oz = min(gz + p["holder_height"], z1) - max(gz, z0)
            if not (ox > 0.0 and oy > 0.0 and oz > 0.0):
                continue
            # along the axis of least overlap, away from the body's centre
            if ox <= oy and ox <= oz:
                sign = 1.0 if gx > (x0 + x1) / 2.0 else -1.0
                f = p["holder_stiffness"] * ox + p["holder_damping"] * (-sign * vx)
                if f > 0.0:
                    fx = fx + sign * f
            elif oy <= oz:
                sign = 1.0 if gy > (y0 + y1) / 2.0 else -1.0
                f = p["holder_stiffness"] * oy + p["holder_damping"] * (-sign * vy)
                if f > 0.0:
                    fy = fy + sign * f
            else:
                sign = 1.0 if gz + p["holder_height"] / 2.0 > (z0 + z1) / 2.0 else -1.0
                f = p["holder_stiffness"] * oz + p["holder_damping"] * (-sign * vz)
                if f > 0.0:
                    fz = fz + sign * f
            if f > 0.0:
                holder = True
                body = BODIES[index][1]
        magnitude = math.sqrt(fx * fx + fy * fy + fz * fz)
        if magnitude > self.force_peak:
            self.force_peak = magnitude
        # on the axes: the force on the spindle, positive against +position motion
        self.force_x, self.force_y, self.force_z = -fx, -fy, -fz
        self.tool_tip_z = tz
        self.contact = body != 0
        self.cutting = cutting
        self.holder_contact = holder
        self.tool_broken = self.phase == 2
        self.body = body

    def step(self) -> None:
        """Advance one sample with the inputs held: the outputs are then the force they give."""
        self.n += 1
        self._contact()

    @property
    def time(self) -> float:
        """Time of the current outputs [s]: ``start_time + n * h``."""
        return self.start_time + self.n * self.h

    # ------------------------------------------------------------- state
    _STATE_FLOATS = ("start_time", "pen_ref", "force_peak", "cut_floor", "force_x", "force_y", "force_z",
                     "tool_tip_z")

    def get_state(self) -> dict[str, Any]:
        """The run's state, its outputs included (a restored run gives them without a step)."""
        state = {k: getattr(self, k) for k in self._STATE_FLOATS}
        state.update(n=self.n, phase=self.phase, body=self.body, entry_face=self.entry_face,
                     entry_body=self.entry_body, contact=int(self.contact),
                     cutting=int(self.cutting), holder_contact=int(self.holder_contact), active=self.active,
                     broken=self.broken)
        return state

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state`'s state; :class:`StateError` names a field no run produces."""
        label = "workspace state"

        def within(key, lo, hi):
            x = state.get(key)
            if isinstance(x, bool) or not isinstance(x, int) or not lo <= x <= hi:
                raise StateError(f"{label}: {key} = {x!r} is outside [{lo}, {hi}]")
            return x

        ints = {"n": within("n", 0, 1 << 53), "phase": within("phase", 0, 2), "body": within("body", 0, 3),
                "entry_face": within("entry_face", -1, 5), "entry_body": within("entry_body", 0, 3),
                "contact": within("contact", 0, 1), "cutting": within("cutting", 0, 1),
                "holder_contact": within("holder_contact", 0, 1), "active": within("active", 0, MAX_TOOLS),
                "broken": within("broken", 0, (1 << (MAX_TOOLS + 1)) - 1)}
        if ints["broken"] >> ints["active"] & 1 and ints["phase"] != 2:
            raise StateError(f"{label}: tool {ints['active']} in the spindle broke before (broken) but its phase "
                             f"{ints['phase']} is not 2")
        floats = {}
        for key in self._STATE_FLOATS:
            x = state.get(key)
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise StateError(f"{label}: {key} = {x!r} is not finite")
            floats[key] = float(x)
        if floats["force_peak"] < 0.0:
            raise StateError(f"{label}: force_peak = {floats['force_peak']!r} is negative")
        if floats["cut_floor"] > self.boxes[0][5]:
            raise StateError(f"{label}: cut_floor = {floats['cut_floor']!r} is above the workpiece's top")
        for key, x in floats.items():
            setattr(self, key, x)
        self._use(ints["active"])
        self.broken = ints["broken"]
        self.n, self.phase, self.body = ints["n"], ints["phase"], ints["body"]
        self.entry_face, self.entry_body = ints["entry_face"], ints["entry_body"]
        self.contact, self.holder_contact = bool(ints["contact"]), bool(ints["holder_contact"])
        self.cutting = bool(ints["cutting"])
        self.tool_broken = self.phase == 2
