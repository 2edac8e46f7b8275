"""The estimator's C core as a shared library for the offline paths, loaded with ctypes.

``libdobguard_estimator`` is built from the very ``core.c`` of the native FMUs (with the generated
``variables.h`` and ``fmu_src/collision_estimator/offline.c``: array entry points, no FMI) under the
native build's flags, into ``dist/offline/`` (named by the sources' digest, so a changed core
builds anew).  :class:`NativeEstimator` runs whole arrays through it and returns what
:meth:`collision_estimator.CollisionEstimator.run` returns, bit-equal to the per-sample
:meth:`~collision_estimator.CollisionEstimator.step` (tested).  :func:`offline_estimator` gives it
where a C compiler is found and the Python core otherwise.

The library also links numpy's ``libnpyrandom`` (numpy's C API for extensions: its distributions on a
Generator's bit generator), so :class:`NativeIdle` generates idle cruise
(:class:`dobguard.detection.fastpath.FastIdle`) with the very normal deviates numpy would draw, and
:meth:`NativeIdle.count` runs generator, estimator and counters in C over hours without arrays.

Why ctypes: the library has a few plain C functions over arrays, ctypes is in the standard library
(no build step at install time, nothing to compile on a machine without a compiler, where the
Python core serves), and the call overhead is per array, not per sample.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from .nativebuild import CFLAGS, NativeBuildError, compiler, estimator_model
from .nativegen import NATIVE_DIR, variables_header

_LIBS: dict[str, ctypes.CDLL] = {}
#: offline.c's IDLE_MAX_SECTIONS, IDLE_MAX_LEVELS, IDLE_MAX_RULES, IDLE_RIPPLE_BLOCK
MAX_SECTIONS, MAX_LEVELS, MAX_RULES, RIPPLE_BLOCK = 8, 32, 8, 256


class IdleGen(ctypes.Structure):
    """offline.c's IdleGen: FastIdle's state (closed loop as second-order sections, random force, cruise)."""

    _fields_ = [("n_sections", ctypes.c_int32 * 2),
                ("sos", ((ctypes.c_double * 6) * MAX_SECTIONS) * 2),
                ("zi", ((ctypes.c_double * 2) * MAX_SECTIONS) * 2),
                ("noise_a", ctypes.c_double), ("noise_b", ctypes.c_double), ("noise_state", ctypes.c_double),
                ("i_ss", ctypes.c_double), ("start_position", ctypes.c_double), ("v_ref", ctypes.c_double),
                ("h", ctypes.c_double), ("ripple_amplitude", ctypes.c_double), ("ripple_period", ctypes.c_double),
                ("direction", ctypes.c_double), ("counts_per_meter", ctypes.c_double),
                ("ripple_sin", ctypes.c_double * RIPPLE_BLOCK), ("ripple_cos", ctypes.c_double * RIPPLE_BLOCK),
                ("k", ctypes.c_int64)]


class IdleCounters(ctypes.Structure):
    """offline.c's IdleCounters: upcrossings of the directional statistic, the paper rule's detections."""

    _fields_ = [("n_levels", ctypes.c_int32), ("n_rules", ctypes.c_int32), ("deadband", ctypes.c_double),
                ("skip", ctypes.c_int64), ("samples", ctypes.c_int64),
                ("levels", ctypes.c_double * MAX_LEVELS), ("counts", ctypes.c_int64 * MAX_LEVELS),
                ("above", ctypes.c_int32 * MAX_LEVELS),
                ("upper", ctypes.c_double * MAX_RULES), ("lower", ctypes.c_double * MAX_RULES),
                ("consecutive", ctypes.c_int64 * MAX_RULES), ("run_up", ctypes.c_int64 * MAX_RULES),
                ("run_lo", ctypes.c_int64 * MAX_RULES), ("rule_counts", ctypes.c_int64 * MAX_RULES),
                ("detections", ctypes.c_int64), ("screen", ctypes.c_int32), ("acknowledge", ctypes.c_int32),
                ("exact", ctypes.c_int64)]
_F64 = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
_U8 = np.ctypeslib.ndpointer(dtype=np.uint8, flags="C_CONTIGUOUS")


def _sources() -> dict[str, bytes]:
    model = estimator_model()
    missing = [name for name in ("core.c", "core.h", "offline.c") if not (Path(model.core_dir) / name).is_file()]
    if missing:  # e.g. a process whose collision_estimator is a pythonfmu FMU's copy (no C files)
        raise NativeBuildError(f"the collision_estimator package at {model.core_dir} has no {', '.join(missing)}")
    files = {name: (Path(model.core_dir) / name).read_bytes() for name in ("core.c", "core.h", "offline.c")}
    files["model.h"] = (NATIVE_DIR / "model.h").read_bytes()
    files["variables.h"] = variables_header(model).encode()
    return files


def numpy_random_library() -> Path | None:
    """numpy's ``npyrandom`` static library (``numpy/random/lib``), or None where this numpy has none."""
    folder = Path(np.random.__file__).parent / "lib"
    for name in ("libnpyrandom.a", "npyrandom.lib"):
        if (folder / name).is_file():
            return folder / name
    return None


def library_path(dest_dir: Path | None = None, defines: tuple[str, ...] = ()) -> Path:
    """Where the library of the present sources and flags goes (``dist/offline/``)."""
    from . import builds

    h = hashlib.sha256(" ".join((*CFLAGS, *defines)).encode())
    for name, data in sorted(_sources().items()):
        h.update(name.encode() + b"\0" + data + b"\0")
    npr = numpy_random_library()  # linked in: numpy's version is part of the library
    h.update(npr.read_bytes() if npr else b"no npyrandom")
    suffix = ".dll" if os.name == "nt" else ".so"
    return Path(dest_dir if dest_dir is not None else builds.DIST / "offline") / \
        f"libdobguard_estimator-{h.hexdigest()[:16]}{suffix}"


def build_library(dest_dir: Path | None = None, defines: tuple[str, ...] = ()) -> Path:
    """Compile the library (if the present sources' one is not there yet) and return its path.

    ``defines``: extra ``-D`` flags (``("-DOFF_PORTABLE",)``: the plain C99 loops, no vector types).

    Raises
    ------
    NativeBuildError
        No C compiler, or it failed.
    """
    out = library_path(dest_dir, defines)
    if out.exists():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="dobguard_corelib_") as tmp:
        for name, data in _sources().items():
            (Path(tmp) / name).write_bytes(data)
        part = Path(tmp) / out.name
        npr = numpy_random_library()
        flags = [*defines, *(["-DOFF_NUMPY_RANDOM"] if npr else [])]
        cmd = [compiler(), *CFLAGS, *flags, "-I.", "-shared", "-o", str(part), "offline.c",
               *([str(npr)] if npr else []), "-lm"]
        proc = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
        if proc.returncode != 0:
            raise NativeBuildError(f"compiling {out.name} failed:\n{' '.join(cmd)}\n{proc.stdout}{proc.stderr}")
        os.replace(part, out)  # atomic: a concurrent process sees the whole library or none
    return out


def load_library(dest_dir: Path | None = None) -> ctypes.CDLL:
    """The loaded library (built first where needed); one per process and sources."""
    path = build_library(dest_dir)
    key = str(path)
    if key not in _LIBS:
        lib = ctypes.CDLL(key)
        lib.est_vars_size.restype = lib.est_state_size.restype = ctypes.c_size_t
        lib.est_defaults.argtypes = [ctypes.c_void_p]
        lib.est_set.argtypes = [ctypes.c_void_p, ctypes.c_uint32, ctypes.c_double]
        lib.est_get.argtypes = [ctypes.c_void_p, ctypes.c_uint32, ctypes.POINTER(ctypes.c_double)]
        lib.est_learnt_size.restype = ctypes.c_size_t
        lib.est_adaptation_outputs.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        lib.est_learnt_get.argtypes = lib.est_learnt_set.argtypes = [ctypes.c_void_p, _F64]
        lib.est_init.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double, ctypes.c_char_p, ctypes.c_size_t]
        lib.est_sample_index.argtypes = [ctypes.c_void_p]
        lib.est_sample_index.restype = ctypes.c_int64
        lib.est_screen_bound.argtypes = [ctypes.c_void_p, _F64, ctypes.c_int, ctypes.c_double, _F64]
        lib.est_run.argtypes = [ctypes.c_void_p, ctypes.c_void_p, _F64, _F64, ctypes.c_void_p, ctypes.c_void_p,
                                ctypes.c_int64, ctypes.c_int, _F64, _F64, _F64, _F64, _U8, _U8, _U8]
        lib.est_run.restype = ctypes.c_int64
        if hasattr(lib, "idle_count"):  # built with numpy's random library
            lib.idle_chunk.argtypes = [ctypes.POINTER(IdleGen), ctypes.c_void_p, ctypes.c_int64, _F64, _F64]
            lib.idle_count.argtypes = [ctypes.POINTER(IdleGen), ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                                       ctypes.c_int64, ctypes.POINTER(IdleCounters)]
            lib.idle_chunk.restype = lib.idle_count.restype = ctypes.c_int
        _LIBS[key] = lib
    return _LIBS[key]


class NativeEstimator:
    """The estimator's C core over arrays: :meth:`run` as :meth:`CollisionEstimator.run`.

    Parameters
    ----------
    preset : str, optional
        ``"x"`` or ``"z"``.
    **parameters
        Any parameter of the variable table; checked by the Python core's rules first
        (the same messages), so an impossible value never reaches C.
    """

    def __init__(self, preset: str | None = None, **parameters: Any) -> None:
        from collision_estimator import CollisionEstimator
        from collision_estimator.variables import VARIABLES

        self._reference = CollisionEstimator(preset, **parameters)  # validates; the parameters it keeps
        self.params = self._reference.params
        self._lib = lib = load_library()
        self._vars = ctypes.create_string_buffer(lib.est_vars_size())
        self._state = ctypes.create_string_buffer(lib.est_state_size())
        lib.est_defaults(self._vars)
        for vr, var in enumerate(VARIABLES):
            if var.causality == "parameter" and var.type in ("Real", "Integer"):
                if lib.est_set(self._vars, vr, float(getattr(self.params, var.name))):
                    raise NativeBuildError(f"the library refused parameter {var.name}")
        self.reset()

    def reset(self, start_time: float = 0.0) -> None:
        """Forget all history (as :meth:`CollisionEstimator.reset`)."""
        msg = ctypes.create_string_buffer(512)
        if self._lib.est_init(self._state, self._vars, float(start_time), msg, len(msg)):
            raise ValueError(msg.value.decode("utf-8", "replace"))
        self.start_time = float(start_time)

    @property
    def sample_index(self) -> int:
        """Samples processed since the last reset."""
        return int(self._lib.est_sample_index(self._state))

    @property
    def adaptation(self) -> tuple[float, float, float, float, float, int]:
        """The adaptation's outputs after the last sample (see :attr:`CollisionEstimator.adaptation`)."""
        from collision_estimator.core import ADAPTATION_OUTPUTS
        from collision_estimator.variables import VARIABLES

        vr = {v.name: i for i, v in enumerate(VARIABLES)}
        self._lib.est_adaptation_outputs(self._state, self._vars)
        value = ctypes.c_double()
        out = []
        for name in ADAPTATION_OUTPUTS:
            if self._lib.est_get(self._vars, vr[name], ctypes.byref(value)):
                raise NativeBuildError(f"the library has no variable {name}")
            out.append(value.value)
        return (*out[:5], int(out[5]))

    def learnt(self) -> dict[str, Any]:
        """The adaptation's learnt model (see :meth:`CollisionEstimator.learnt`)."""
        from collision_estimator.core import ADAPT_INFO, ADAPT_TERMS

        buf = np.empty(int(self._lib.est_learnt_size()))
        self._lib.est_learnt_get(self._state, buf)
        t = ADAPT_TERMS
        return {"adapt_information": buf[:ADAPT_INFO].tolist(), "adapt_vector": buf[ADAPT_INFO:ADAPT_INFO + t].tolist(),
                "adapt_parameters": buf[ADAPT_INFO + t:ADAPT_INFO + 2 * t].tolist(),
                "adapt_variance": float(buf[ADAPT_INFO + 2 * t]), "adapt_filter_variance": buf[ADAPT_INFO + 2 * t + 1:].tolist()}

    def load_learnt(self, learnt: dict[str, Any]) -> None:
        """Start the adaptation from a learnt model (see :meth:`CollisionEstimator.load_learnt`: its checks)."""
        from collision_estimator import CollisionEstimator

        check = CollisionEstimator(**self.params.as_dict())
        check.load_learnt(learnt)  # refuses what a run cannot produce, with the core's words
        model = check.learnt()
        buf = np.array(model["adapt_information"] + model["adapt_vector"] + model["adapt_parameters"]
                       + [model["adapt_variance"]] + model["adapt_filter_variance"])
        self._lib.est_learnt_set(self._state, buf)

    def snapshot(self) -> tuple[bytes, bytes, float]:
        """The whole C state (run state, outputs, start time), for :meth:`restore` on this estimator or
        one made with the same parameters: e.g. a warmed-up adaptation that several runs continue from."""
        return self._state.raw, self._vars.raw, self.start_time

    def restore(self, snapshot: tuple[bytes, bytes, float]) -> None:
        """Continue from a :meth:`snapshot` of an estimator with the same parameters."""
        state, variables, start_time = snapshot
        if len(state) != len(self._state.raw) or len(variables) != len(self._vars.raw):
            raise ValueError("not a snapshot of this library's estimator")
        ctypes.memmove(self._state, state, len(state))
        ctypes.memmove(self._vars, variables, len(variables))
        self.start_time = float(start_time)

    def run(self, current_ref, position, acknowledge=None, cutting=None, auto_acknowledge=False):
        """Process whole arrays (see :meth:`CollisionEstimator.run`, ``auto_acknowledge`` too); continues
        from the state.

        Raises
        ------
        collision_estimator.core.InputError
            A NaN or Inf sample, naming the input and the index; the state is left as it was.
        """
        from collision_estimator.core import EstimatorResult, check_finite_array

        cur = np.ascontiguousarray(current_ref, dtype=np.float64)
        pos = np.ascontiguousarray(position, dtype=np.float64)
        if cur.ndim != 1 or cur.shape != pos.shape:
            raise ValueError(f"current_ref and position must be 1-D of one length, got {cur.shape} and {pos.shape}")
        for name, x in (("current_ref", cur), ("position", pos)):
            check_finite_array(x, name, self.sample_index)  # the Python core's check and message
        n = cur.size
        ack = None if acknowledge is None else np.ascontiguousarray(acknowledge, dtype=np.uint8)
        cut = None if cutting is None else np.ascontiguousarray(cutting, dtype=np.uint8)
        first = self.sample_index
        f_dist, f_col, vel, stat = (np.empty(n) for _ in range(4))
        col, exc, det = np.empty(n, np.uint8), np.empty(n, np.uint8), np.empty(n, np.uint8)
        if self._lib.est_run(self._state, self._vars, cur, pos,
                             None if ack is None else ack.ctypes.data_as(ctypes.c_void_p),
                             None if cut is None else cut.ctypes.data_as(ctypes.c_void_p),
                             n, int(bool(auto_acknowledge) and ack is None), f_dist, f_col, vel, stat, col, exc,
                             det) < 0:
            raise MemoryError("the estimator's C core could not allocate its work arrays")
        return EstimatorResult(force_disturbance=f_dist, force_collision=f_col, velocity=vel,
                               collision=col.astype(bool), exceeding=exc.astype(bool),
                               detections=first + np.flatnonzero(det), first_index=first, statistic=stat)


class NativeIdle:
    """FastIdle's generator in C (``idle_chunk``), and generator, estimator and counters over hours
    (``idle_count``); the state lives here, the normal deviates come from ``fast.rng`` (numpy's own
    generator, so the Python path draws the same).

    Parameters
    ----------
    fast : dobguard.detection.fastpath.FastIdle
        Its closed loop, noise and cruise, at its present state; its estimator must be a
        :class:`NativeEstimator` for :meth:`count`.

    Raises
    ------
    NativeBuildError
        The library was built without numpy's random library, or the loop has too many sections.
    """

    def __init__(self, fast) -> None:
        self._lib = lib = load_library()
        if not hasattr(lib, "idle_count"):
            raise NativeBuildError("the offline library was built without numpy's random library (npyrandom)")
        self.fast = fast
        g = IdleGen()
        for out, (sos, zi) in enumerate(zip(fast.sos, fast.zi)):
            if sos.shape[0] > MAX_SECTIONS:
                raise NativeBuildError(f"the idle loop has {sos.shape[0]} sections, the C generator {MAX_SECTIONS}")
            g.n_sections[out] = sos.shape[0]
            for i in range(sos.shape[0]):
                g.sos[out][i][:] = [float(c) for c in sos[i]]
                g.zi[out][i][:] = [float(c) for c in zi[i]]
        p = fast.plant.p
        g.noise_a, g.noise_b, g.noise_state = float(fast.noise_a), float(fast.noise_b), float(fast.noise_state)
        g.i_ss, g.start_position, g.v_ref = float(fast.i_ss), float(p["start_position"]), float(fast.v_ref)
        g.h, g.ripple_amplitude = float(fast.plant.h), float(p["ripple_amplitude"])
        g.ripple_period, g.direction = float(p["ripple_period"]), float(fast.direction)
        g.counts_per_meter, g.k = float(fast.plant.counts_per_meter), int(fast.k)
        g.ripple_sin[:] = [float(v) for v in fast.ripple_table[0]]
        g.ripple_cos[:] = [float(v) for v in fast.ripple_table[1]]
        self.gen = g
        self._bitgen = fast.rng.bit_generator

    def _sync(self) -> None:
        """Write the C state back into the FastIdle (its Python path continues from there)."""
        g, fast = self.gen, self.fast
        for out in range(2):
            for i in range(g.n_sections[out]):
                fast.zi[out][i] = list(g.zi[out][i])
        fast.noise_state, fast.k = g.noise_state, g.k

    def chunk(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The next ``n`` samples of (current_ref [A], encoder position [m]), as FastIdle.chunk."""
        cur, pos = np.empty(n), np.empty(n)
        with self._bitgen.lock:
            rc = self._lib.idle_chunk(ctypes.byref(self.gen), self._bitgen.ctypes.bit_generator.value, n, cur, pos)
        if rc:
            raise NativeBuildError(f"idle_chunk refused the generator's state ({rc})")
        self._sync()
        return cur, pos

    def count(self, n: int, levels, rules, skip: int, deadband: float, counters: "IdleCounters | None" = None,
              screen: bool = True, acknowledge: bool = False) -> IdleCounters:
        """Generate ``n`` samples, run the estimator on them and count (``counters`` carried on, or new).

        ``levels``: upcrossing levels of the directional statistic; ``rules``: (upper, lower,
        consecutive) of the paper rule on F_col^; ``skip``: samples not counted at the start;
        ``acknowledge``: each alarm acknowledged once its exceedance ends (``auto_acknowledge``);
        ``screen``: detector 1's bank exactly only where its statistic may reach a level or the
        threshold (a float estimate with a proven margin decides; the same counts, tested).
        """
        est = self.fast.est
        if not isinstance(est, NativeEstimator):
            raise NativeBuildError("NativeIdle.count needs the estimator's C core")
        c = counters
        if c is None:
            levels, rules = list(levels), list(rules)
            if len(levels) > MAX_LEVELS or len(rules) > MAX_RULES:
                raise ValueError(f"at most {MAX_LEVELS} levels and {MAX_RULES} rules, got {len(levels)}, {len(rules)}")
            c = IdleCounters()
            c.n_levels, c.n_rules, c.deadband, c.skip = len(levels), len(rules), float(deadband), int(skip)
            c.screen = 1 if screen else 0
            c.acknowledge = 1 if acknowledge else 0
            for i, u in enumerate(levels):
                c.levels[i] = float(u)
            for i, (upper, lower, consecutive) in enumerate(rules):
                c.upper[i], c.lower[i], c.consecutive[i] = float(upper), float(lower), int(consecutive)
        with self._bitgen.lock:
            rc = self._lib.idle_count(ctypes.byref(self.gen), self._bitgen.ctypes.bit_generator.value, est._state,
                                      est._vars, n, ctypes.byref(c))
        if rc == -1:
            raise MemoryError("the idle generator could not allocate its work arrays")
        if rc:
            raise NativeBuildError(f"idle_count refused its state ({rc})")
        self._sync()
        return c


def offline_estimator(preset: str | None = None, native: bool | None = None, **parameters: Any):
    """The fastest estimator core for arrays: :class:`NativeEstimator` where the library builds (a C
    compiler is found), else :class:`collision_estimator.CollisionEstimator`.

    Parameters
    ----------
    native : bool, optional
        True: the C core or NativeBuildError; False: the Python core; None (default): C if it builds.
    """
    from collision_estimator import CollisionEstimator

    if native is False:
        return CollisionEstimator(preset, **parameters)
    try:
        return NativeEstimator(preset, **parameters)
    except NativeBuildError:
        if native:
            raise
        return CollisionEstimator(preset, **parameters)
