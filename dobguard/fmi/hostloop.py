"""A master's step loop in C (``hostloop.c``) over FMUs FMPy has loaded and initialized.

The masters of the bench (:mod:`dobguard.bench.master`), the machine (:mod:`dobguard.machine.bench`)
and the machine's SSP (:mod:`dobguard.machine.ssp`) step native FMUs through it: at each
communication point t_k = t0 + k h every FMU whose point it is has its outputs read, every connection
copies a source's output to a target's input, and each such FMU steps by its own H = every * h
(Jacobi); a row records the time and every FMU's outputs.  The FMI calls are the ones the Python
loops make, in their order, so the rows are the same bits (tested against them); what it saves is
the interpreter's few microseconds between calls.  Built with the native FMUs' flags into
``dist/offline/`` (named by its source's digest); where no C compiler is found, or a component is a
pythonfmu FMU (its calls need the interpreter), the masters keep their Python loops.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import tempfile
from pathlib import Path
from typing import Sequence

import numpy as np

from .fmurun import FmuError, FmuInstance

SOURCE = Path(__file__).with_name("hostloop.c")
#: Most outputs (or inputs) of one type one FMU may have in the loop (the C buffers' size)
MAX_VARS = 256
TYPES = ("Real", "Integer", "Boolean")
#: A variable's type in either standard -> the loop's name of it
_KIND = {"Real": "Real", "Float64": "Real", "Integer": "Integer", "Int32": "Integer", "Boolean": "Boolean"}

_UINTP, _I32P = ctypes.POINTER(ctypes.c_uint), ctypes.POINTER(ctypes.c_int32)


class _HlFmu(ctypes.Structure):
    _fields_ = [("instance", ctypes.c_void_p), ("fmi_version", ctypes.c_int32), ("every", ctypes.c_int32),
                ("get_real", ctypes.c_void_p), ("get_integer", ctypes.c_void_p), ("get_boolean", ctypes.c_void_p),
                ("set_real", ctypes.c_void_p), ("set_integer", ctypes.c_void_p), ("set_boolean", ctypes.c_void_p),
                ("do_step", ctypes.c_void_p),
                ("n_real", ctypes.c_int32), ("n_integer", ctypes.c_int32), ("n_boolean", ctypes.c_int32),
                ("vr_real", _UINTP), ("vr_integer", _UINTP), ("vr_boolean", _UINTP),
                ("n_in_real", ctypes.c_int32), ("n_in_integer", ctypes.c_int32), ("n_in_boolean", ctypes.c_int32),
                ("vr_in_real", _UINTP), ("vr_in_integer", _UINTP), ("vr_in_boolean", _UINTP),
                ("src_real_fmu", _I32P), ("src_real_index", _I32P),
                ("src_integer_fmu", _I32P), ("src_integer_index", _I32P),
                ("src_boolean_fmu", _I32P), ("src_boolean_index", _I32P),
                ("real", ctypes.POINTER(ctypes.c_double)), ("integer", _I32P), ("boolean", _I32P)]


def library_path(dest_dir: Path | None = None) -> Path:
    """Where the library of the present source and flags goes (``dist/offline/``)."""
    from . import builds
    from .nativebuild import CFLAGS

    h = hashlib.sha256(" ".join(CFLAGS).encode() + b"\0" + SOURCE.read_bytes())
    suffix = ".dll" if os.name == "nt" else ".so"
    return Path(dest_dir if dest_dir is not None else builds.DIST / "offline") / \
        f"libdobguard_hostloop-{h.hexdigest()[:16]}{suffix}"


def build_library(dest_dir: Path | None = None, extra_flags: tuple = ()) -> Path:
    """Compile the library where the present source's is not there yet; its path.

    ``extra_flags``: more compiler flags (a sanitizer's, for the tests); such a library is always
    built anew into ``dest_dir`` under the same name.

    Raises
    ------
    dobguard.fmi.nativebuild.NativeBuildError
        No C compiler, or it failed.
    """
    from .nativebuild import CFLAGS, NativeBuildError, compiler

    out = library_path(dest_dir)
    if out.exists() and not extra_flags:
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="dobguard_hostloop_") as tmp:
        part = Path(tmp) / out.name
        cmd = [compiler(), *CFLAGS, *extra_flags, "-shared", "-o", str(part), str(SOURCE)]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise NativeBuildError(f"compiling {out.name} failed:\n{' '.join(cmd)}\n{proc.stdout}{proc.stderr}")
        os.replace(part, out)  # atomic: a concurrent process sees the whole library or none
    return out


_LOADED: dict[Path, ctypes.CDLL] = {}


def load_library(dest_dir: Path | None = None) -> ctypes.CDLL | None:
    """The loaded library (built first where needed), or None where no C compiler is found (a compiler
    that fails on it raises: that is a defect, not a machine without one)."""
    from .nativebuild import NativeBuildError, compiler

    try:
        compiler()
    except NativeBuildError:
        return None
    return open_library(build_library(dest_dir))


def open_library(path: Path) -> ctypes.CDLL:
    """Load a built library (once per process and path) with its functions' signatures."""
    path = Path(path)
    if path not in _LOADED:
        lib = ctypes.CDLL(str(path))
        lib.hl_check.restype = ctypes.c_int
        lib.hl_check.argtypes = (ctypes.POINTER(_HlFmu), ctypes.c_int32)
        lib.hl_run.restype = ctypes.c_int
        lib.hl_run.argtypes = (ctypes.POINTER(_HlFmu), ctypes.c_int32, ctypes.c_int64, ctypes.c_int64, ctypes.c_int64,
                               ctypes.c_double, ctypes.c_double, ctypes.POINTER(ctypes.c_double), ctypes.c_int64,
                               ctypes.POINTER(ctypes.c_int32), ctypes.POINTER(ctypes.c_int64),
                               ctypes.POINTER(ctypes.c_int32))
        _LOADED[path] = lib
    return _LOADED[path]


def usable(instances: Sequence[FmuInstance]) -> bool:
    """The C loop can drive these instances: all native (a pythonfmu FMU's calls need the interpreter)
    and the library builds here."""
    return all(inst.native for inst in instances) and load_library() is not None


_NAMES = {2: ("fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean",
              "fmi2DoStep"),
          3: ("fmi3GetFloat64", "fmi3GetInt32", "fmi3GetBoolean", "fmi3SetFloat64", "fmi3SetInt32", "fmi3SetBoolean",
              "fmi3DoStep")}


class HostLoop:
    """The C loop over ``instances``, each initialized and left in Step Mode by the caller.

    Parameters
    ----------
    instances : sequence of FmuInstance
        The FMUs (native, FMI 2.0 or 3.0).
    outputs : sequence of dict
        Per instance, type (``Real``, ``Integer``, ``Boolean``) -> the outputs read at its points.
    connections : sequence of tuple
        (source index, source output, target index, target input), Real, Integer or Boolean; the source output
        must be among the source's ``outputs``.
    every : sequence of int, optional
        Per instance, its communication step in samples (default 1 each).

    Attributes
    ----------
    columns : tuple of (int, str)
        What each column after ``time`` of a row is: (instance index, output name).
    """

    def __init__(self, instances: Sequence[FmuInstance], outputs: Sequence[dict], connections,
                 every: Sequence[int] | None = None) -> None:
        self.lib = load_library()
        if self.lib is None:
            raise RuntimeError("the C host loop needs a C compiler")
        self.instances = list(instances)
        every = list(every) if every is not None else [1] * len(self.instances)
        self._keep: list = []  # the arrays the structures point into
        self.fmus = (_HlFmu * len(self.instances))()
        index = []
        for i, (inst, outs) in enumerate(zip(self.instances, outputs)):
            names = {t: list(outs.get(t, ())) for t in TYPES}
            index.append({(t, name): k for t in TYPES for k, name in enumerate(names[t])})
            f = self.fmus[i]
            f.instance = inst.c
            f.fmi_version = inst.fmi_version
            f.every = int(every[i])
            funcs = inst.fmu._functions
            for field, name in zip(("get_real", "get_integer", "get_boolean", "set_real", "set_integer", "set_boolean",
                                    "do_step"), _NAMES[inst.fmi_version]):
                setattr(f, field, ctypes.cast(funcs[name], ctypes.c_void_p).value)
            for t, n_field, vr_field, buf_field, ctype in (("Real", "n_real", "vr_real", "real", ctypes.c_double),
                                                           ("Integer", "n_integer", "vr_integer", "integer", ctypes.c_int32),
                                                           ("Boolean", "n_boolean", "vr_boolean", "boolean", ctypes.c_int32)):
                if len(names[t]) > MAX_VARS:
                    raise ValueError(f"{inst.path.name}: more than {MAX_VARS} {t} outputs for the C loop")
                vrs = self._array(ctypes.c_uint, [inst.variables[n].vr for n in names[t]])
                setattr(f, n_field, len(names[t]))
                setattr(f, vr_field, ctypes.cast(vrs, _UINTP))
                buf = self._array(ctype, [0] * max(1, len(names[t])))
                setattr(f, buf_field, ctypes.cast(buf, ctypes.POINTER(ctype)))
        self.columns = tuple((i, name) for i, outs in enumerate(outputs) for t in TYPES for name in outs.get(t, ()))
        inputs = [{"Real": [], "Integer": [], "Boolean": []} for _ in self.instances]
        for src, out, dst, inp in connections:
            typ = _KIND.get(self.instances[src].variables[out].type)
            if typ not in TYPES or _KIND.get(self.instances[dst].variables[inp].type) != typ:
                raise ValueError(f"connection {out} -> {inp}: only connections of one type (Real, Integer, Boolean)")
            if (typ, out) not in index[src]:
                raise ValueError(f"connection {out} -> {inp}: {out} is not among instance {src}'s outputs read")
            inputs[dst][typ].append((self.instances[dst].variables[inp].vr, src, index[src][(typ, out)]))
        for i, ins in enumerate(inputs):
            f = self.fmus[i]
            for t, n_field, vr_field, fmu_field, idx_field in (
                    ("Real", "n_in_real", "vr_in_real", "src_real_fmu", "src_real_index"),
                    ("Integer", "n_in_integer", "vr_in_integer", "src_integer_fmu", "src_integer_index"),
                    ("Boolean", "n_in_boolean", "vr_in_boolean", "src_boolean_fmu", "src_boolean_index")):
                conns = ins[t]
                if len(conns) > MAX_VARS:
                    raise ValueError(f"more than {MAX_VARS} {t} inputs for the C loop")
                setattr(f, n_field, len(conns))
                setattr(f, vr_field, ctypes.cast(self._array(ctypes.c_uint, [c[0] for c in conns]), _UINTP))
                setattr(f, fmu_field, ctypes.cast(self._array(ctypes.c_int32, [c[1] for c in conns]), _I32P))
                setattr(f, idx_field, ctypes.cast(self._array(ctypes.c_int32, [c[2] for c in conns]), _I32P))
        if self.lib.hl_check(self.fmus, len(self.instances)) != 0:
            raise ValueError("the C loop's tables do not fit its buffers")
        self.width = 1 + len(self.columns)

    def _array(self, ctype, values):
        arr = (ctype * max(1, len(values)))(*values)
        self._keep.append(arr)
        return arr

    def chunks(self, n: int, t0: float, h: float, size: int = 1 << 14):
        """The rows of the points 0 .. n, ``size`` at a time (a generator; memory bounded by ``size``).

        Raises
        ------
        FmuError
            As :meth:`run`: ``exc.partial`` holds the rows of the failing chunk before the refusal.
        """
        k = 0
        while k <= n:
            raw = self.run(k, k + size, n, t0, h)
            yield raw
            k += len(raw)

    def run(self, k_begin: int, k_end: int, n: int, t0: float, h: float) -> np.ndarray:
        """Rows of the points k_begin .. k_end - 1 (the last at most n: n has no step after it), as a
        float array (rows, 1 + len(columns)).

        Raises
        ------
        FmuError
            A call returned Error or Fatal: the FMU's log; ``exc.partial`` holds the rows before.
        """
        k_end = min(k_end, n + 1)
        rows = np.empty((max(0, k_end - k_begin), self.width))
        who, at, call = ctypes.c_int32(-1), ctypes.c_int64(-1), ctypes.c_int32(-1)
        st = self.lib.hl_run(self.fmus, len(self.instances), k_begin, k_end, n, t0, h,
                             rows.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), self.width,
                             ctypes.byref(who), ctypes.byref(at), ctypes.byref(call))
        if st > 1:
            inst = self.instances[who.value]
            what = ("get", "set", "DoStep")[call.value]
            t = t0 + at.value * h
            err = FmuError(f"fmi{inst.fmi_version}{what} ({inst.path.stem})", st, inst.messages, t)
            # the rows before the failing point (a failed read leaves its row unwritten, a failed
            # set or step has written it)
            err.partial = rows[:at.value - k_begin + (0 if call.value == 0 else 1)]
            raise err
        return rows
