"""Presets: the paper's two axes and its collision tests, with the physics written down.

Axes (Tables 1-2 of the paper; true plant values)
-------------------------------------------------
x: stage 55 kg, screw inertia reflected 172 kg (Ma = 227 kg), Da = 667 N/(m/s).
   True Coulomb friction 89.3 N = the nominal 104 N minus the paper's idle mean
   -14.7 N: feeding in +x at 50 m/min, the nominal model then leaves that mean.
z: stage 175 kg, reflected 205 kg (Ma = 380 kg), Da = 1968 N/(m/s), vertical
   (+z up, gravity 9.80665).  The tests feed downwards (-z); there the Coulomb
   term of the estimate is +(Can - Ca), so Ca = 240 - 10.8 = 229.2 N leaves the
   paper's +10.8 N.
The random force's std is calibrated so that the paper's estimator gives the
paper's idle sigma (81.3 N x, 128.6 N z) at 50 m/min (tests/test_plant.py).

Collision tests (all at 50 m/min, contact during cruise)
--------------------------------------------------------
x, HSS drills side-on (cantilever, effective diameter 0.8 d, overhang 45 mm,
E = 210 GPa, bending strength 3.5 GPa, the top of HSS's 2.5-3.5 GPa):

    d = 7 mm: k = 3EI/L^3 = 3.34e5 N/m, F_break = sigma pi de^3/(32 L) = 1341 N
    d = 5 mm: k = 8.69e4 N/m,           F_break = 489 N
    d = 3 mm: k = 1.13e4 N/m,           F_break = 106 N

At 0.833 m/s the force rises at k*v: 2.8e5 N/s for 7 mm (break after 4.8 ms),
7.2e4 N/s for 5 mm (6.8 ms), 9.4e3 N/s for 3 mm (11 ms).  The estimate lags
the ramp by 2/g = 1.33 ms, so its peak is about F_break - 1.33 ms * k*v: the
5 mm drill sits near the 391.8 N threshold (detected for 8 of 12 noise seeds
with 3.5 GPa, 4 of 12 with 3 GPa), the 3 mm drill far below it.

z, a 3 mm long drill end-on (overhang 80 mm): axial stiffness E A/L = 1.19e7 N/m,
buckling load (fixed at the chuck, tip caught in the workpiece: pinned,
effective length 0.7 L) pi^2 E I/(0.7 L)^2 = 1.08 kN, far above the 90 N of
bending.  An elastic column reaches its bending strength after only ~0.1 mm of
post-buckling shortening, which the estimator could not see; the paper's z
record (the estimate above 653.8 N twice) implies the buckled drill is pushed
at about its buckling load over millimetres before it snaps.  The preset takes
2 mm (``tool_yield_travel``, a calibrated assumption, not derived) and a second
hit of the broken drill after a further 3 mm.
"""

from __future__ import annotations

from typing import Any

from .errors import ParameterError

_REFLECT = (0.016 / (2 * 3.141592653589793)) ** 2

AXES: dict[str, dict[str, Any]] = {
    "x": {},
    "z": dict(mass_stage=175.0, screw_inertia=205.0 * _REFLECT, damping=1968.0, coulomb=229.2,
              stiction=280.0, ripple_amplitude=25.0, gravity=9.80665, start_position=0.0,
              end_position=-0.4, noise_force_std=205.0),
}

_DRILL_X = dict(impact_type=6, tool_loading=0, tool_overhang=0.045, tool_modulus=210e9,
                tool_strength=3.5e9, contact_position=0.3, contact_side=1)

IMPACTS: dict[str, dict[str, Any]] = {
    "drill_7mm_x": dict(_DRILL_X, tool_diameter=0.007),
    "drill_5mm_x": dict(_DRILL_X, tool_diameter=0.005),
    "drill_3mm_x": dict(_DRILL_X, tool_diameter=0.003),
    "long_drill_3mm_z": dict(impact_type=6, tool_loading=1, tool_diameter=0.003, tool_overhang=0.08,
                             tool_modulus=210e9, tool_strength=3.0e9, tool_yield_travel=0.002,
                             second_hit_gap=0.003, contact_position=-0.2, contact_side=-1),
    "obstacle_x": dict(impact_type=7, contact_position=0.3, contact_side=1,
                       obstacle_stiffness=5e7, obstacle_damping=2000.0),
}


def preset_parameters(axis: str | None = None, impact: str | None = None) -> dict[str, Any]:
    """Parameter values of an axis preset combined with an impact preset.

    Raises
    ------
    ValueError
        An unknown preset name (the message lists the known ones).
    """
    out: dict[str, Any] = {}
    if axis is not None:
        if axis not in AXES:
            raise ParameterError(f"unknown axis preset '{axis}'; known: {', '.join(AXES)}")
        out.update(AXES[axis])
    if impact is not None:
        if impact not in IMPACTS:
            raise ParameterError(f"unknown impact preset '{impact}'; known: {', '.join(IMPACTS)}")
        out.update(IMPACTS[impact])
    return out
