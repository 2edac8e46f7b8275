"""Analytic test signals for the estimator: motions and the current that explains them.

Used by the demo and the tests before the plant FMU exists, and as an
independent reference afterwards: the current is computed from eq. (8) with
exact derivatives, so a correct estimator returns the injected force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Motion:
    """Sampled rigid-body motion: time [s], position [m], velocity [m/s], acceleration [m/s2]."""

    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


def trapezoidal_move(n: int, h: float, feed: float, accel: float, z0: float = 0.0,
                     t_start: float = 0.0) -> Motion:
    """Constant-acceleration start from rest at ``t_start``, then cruise at ``feed``.

    Parameters
    ----------
    n : int
        Number of samples (sample k at ``k*h``).
    h : float
        Sample time [s].
    feed : float
        Cruise velocity [m/s] (sign gives the direction).
    accel : float
        Acceleration magnitude [m/s2] (> 0).
    z0 : float
        Start position [m].
    t_start : float
        Time the motion starts [s]; the axis is at rest before.
    """
    t = np.arange(n) * h
    tau = np.clip(t - t_start, 0.0, None)
    t_acc = abs(feed) / accel
    a_s = math.copysign(accel, feed)
    in_acc = tau < t_acc
    acc = np.where((t >= t_start) & in_acc, a_s, 0.0)
    vel = np.where(in_acc, a_s * tau, feed)
    pos = z0 + np.where(in_acc, 0.5 * a_s * tau ** 2, 0.5 * a_s * t_acc ** 2 + feed * (tau - t_acc))
    return Motion(t, pos, vel, acc)


def explaining_current(motion: Motion, torque_constant: float, lead: float, mass_total: float,
                       mass_stage: float, damping: float, coulomb: float, gravity: float,
                       force_external: np.ndarray | float = 0.0) -> np.ndarray:
    """Current reference [A] that produces ``motion`` under eq. (8) with an external force.

    ``(2 pi / l) Kt I = Ma z'' + F_ext + Mz g + Da z' + Ca sgn(z')``: positive
    current accelerates towards +position.
    """
    force = (mass_total * motion.acceleration + force_external + mass_stage * gravity
             + damping * motion.velocity + coulomb * np.sign(motion.velocity))
    return force * lead / (2.0 * math.pi * torque_constant)


def half_sine_pulse(time: np.ndarray, onset: float, duration: float, peak: float) -> np.ndarray:
    """Half-sine force pulse [N] starting at ``onset`` [s], lasting ``duration`` [s]."""
    tau = (time - onset) / duration
    return np.where((tau >= 0.0) & (tau <= 1.0), peak * np.sin(np.pi * np.clip(tau, 0.0, 1.0)), 0.0)


def quantize(position: np.ndarray, lead: float, bits: int = 20) -> np.ndarray:
    """Encoder quantization of a stage position: ``bits`` per screw revolution."""
    step = lead / (1 << bits)
    return np.round(position / step) * step
