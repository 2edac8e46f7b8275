"""The NC component: its core plays a path table (against the planner's own profile), its three builds
(native FMI 2.0 and 3.0, pythonfmu) are the core bit for bit, a malformed table is refused with the
same words by the core and the C reader, a saved state continues the run and a forged one is refused,
and the NC drives three BallScrewAxis plants (reference_source = 1) along the program."""

import math
import struct

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from ballscrew_axis import BallScrewAxis
from dobguard.fmi.fmurun import NC_OUTPUTS_BOOL, NC_OUTPUTS_REAL, FmuError, FmuInstance, run_nc_fmu
from dobguard.machine.programs import example_tables
from nc_program import NcProgram, StateError, TableError
from nc_program.core import HEADER, _hex

H = 0.000125
COLUMNS = ("time",) + NC_OUTPUTS_REAL + NC_OUTPUTS_BOOL + ("line",)


def core_rows(n, alarm_at=None, **params):
    nc = NcProgram(**params)
    if alarm_at is None:
        r = nc.simulate(n)
    else:  # alarm_y from step alarm_at on
        rows = [tuple(getattr(nc, k) for k in COLUMNS)]
        for k in range(n):
            nc.alarm_y = k >= alarm_at
            nc.step()
            rows.append(tuple(getattr(nc, k2) for k2 in COLUMNS))
        r = {name: np.array(col) for name, col in zip(COLUMNS, zip(*rows))}
    return np.column_stack([np.asarray(r[k], dtype=float) for k in COLUMNS])


def fmu_rows(out):
    return np.column_stack([np.asarray(out[k], dtype=float) for k in COLUMNS])


def assert_bit_equal(got, ref):
    if got.tobytes() != ref.tobytes():
        row, col = np.argwhere((got != ref) | (np.signbit(got) != np.signbit(ref)))[0]
        raise AssertionError(f"first difference at sample {row}, {COLUMNS[col]}: {got[row, col]!r} vs {ref[row, col]!r}")


@pytest.fixture(scope="module")
def table():
    return example_tables()["pocket_drill.path"]


# ------------------------------------------------------------------ the core
def test_the_core_plays_the_tables_profile_one_sample_ahead(table):
    """At program time tau the path position is the phase's cubic (evaluated here from the table by
    hand); the outputs of sample n are the point of sample n + 1; before the delay the start, after
    the end the end point with program_done."""
    nc = NcProgram(table=table, start_delay=0.01)
    r = nc.simulate(int((table.end_time + 0.02) / H))
    k = 20000  # inside the program
    tau = (k + 1) * H - 0.01
    t, i, s0, v0, a0, j = max((p for p in table.phases if p[0] <= tau), key=lambda p: p[0])
    b = table.blocks[i]
    d = tau - t
    s = s0 + v0 * d + a0 * d * d / 2 + j * d ** 3 / 6
    if b.kind <= 1:
        want = b.p0[0] + b.u[0] * s
    elif b.kind == 4:
        want = b.p0[0]
    else:
        want = b.center[0] + b.radius * math.cos(b.theta0 + b.w * s)
    assert r["position_x"][k] == pytest.approx(want, abs=1e-15)
    assert r["line"][k] == b.line
    first = round(0.01 / H) - 1  # row 79 is the point of sample 80, the program's start
    assert np.all(r["position_z"][:first] == table.start[2]) and np.all(r["line"][:first] == 0)
    assert r["program_done"][-1] and not r["program_done"][:-200].any()
    assert tuple(r[f"position_{a}"][-1] for a in "xyz") == table.end


def test_a_state_restores_the_run_and_a_forged_one_is_refused():
    nc = NcProgram()
    for _ in range(5000):
        nc.step()
    saved = nc.get_state()
    ahead = nc.simulate(300)
    nc.set_state(saved)
    again = nc.simulate(300)
    assert all(np.array_equal(ahead[k], again[k]) for k in ahead)
    for bad, words in ((dict(saved, n=-5), "NC state: n = -5 is outside [0, 9007199254740992]"),
                       (dict(saved, start_time=math.inf), "NC state: start_time = inf is not finite")):
        with pytest.raises(StateError, match=words.replace("[", r"\[").replace("]", r"\]")):
            nc.set_state(bad)


# ------------------------------------------------------------------ the FMUs
@pytest.mark.parametrize("version", (2, 3), ids=("fmi2", "fmi3"))
def test_the_native_fmus_validate_and_play_the_program_like_the_core(native_nc, version, table):
    assert validate_fmu(str(native_nc[version])) == []
    n = int((table.end_time + 0.05) / H)
    ref = core_rows(n)
    with FmuInstance(native_nc[version], "nc") as inst:
        got = fmu_rows(run_nc_fmu(inst, n))
    assert_bit_equal(got, ref)
    # and from a table given by path, with another delay and start time
    with FmuInstance(native_nc[version], "nc") as inst:
        got = fmu_rows(run_nc_fmu(inst, 4000, {"start_delay": 0.2}, start_time=3.0))
    ref = core_rows(4000, start_delay=0.2)
    ref[:, 0] += 3.0
    assert np.allclose(got[:, 0], ref[:, 0], rtol=0, atol=1e-12)
    got[:, 0] = ref[:, 0]
    assert_bit_equal(got, ref)


def test_an_alarm_stops_every_drive_and_holds_the_program_where_it_is():
    """alarm_y from step 9000 (the program mid-move): stop at the end of that step, the references
    frozen at rest from then on, the program not done; without feed_hold it plays on."""
    n, k = 12000, 9000
    held = core_rows(n, alarm_at=k)
    free = core_rows(n, alarm_at=k, feed_hold=False)
    plain = core_rows(n)
    col = {c: i for i, c in enumerate(COLUMNS)}
    assert not held[:k + 1, col["stop"]].any() and held[k + 1:, col["stop"]].all()
    assert np.array_equal(held[:k + 1], plain[:k + 1])
    frozen = held[k + 1:]
    assert (frozen[:, col["position_x"]] == held[k, col["position_x"]]).all() or \
        (frozen[:, col["position_x"]] == frozen[0, col["position_x"]]).all()
    assert not frozen[:, [col[f"velocity_{a}"] for a in "xyz"]].any() and frozen[:, col["held"]].all()
    assert np.any(plain[k + 1:k + 2000, [col[f"velocity_{a}"] for a in "xyz"]] != 0.0)  # it was moving there
    free_cols = [col[c] for c in COLUMNS if c not in ("stop", "time")]
    assert np.array_equal(free[:, free_cols], plain[:, free_cols]) and free[k + 1:, col["stop"]].all()


@pytest.mark.parametrize("version", (2, 3), ids=("fmi2", "fmi3"))
def test_the_native_feed_hold_is_the_cores(native_nc, version):
    n, k = 12000, 9000
    alarms = np.arange(n) >= k
    with FmuInstance(native_nc[version], "hold") as inst:
        got = fmu_rows(run_nc_fmu(inst, n, alarms={"alarm_y": alarms}))
    assert_bit_equal(got, core_rows(n, alarm_at=k))


def test_the_pythonfmu_fmu_plays_the_program_like_the_core(nc_fmu):
    assert validate_fmu(str(nc_fmu)) == []
    n = 12000
    with FmuInstance(nc_fmu, "nc") as inst:
        got = fmu_rows(run_nc_fmu(inst, n, alarms={"alarm_y": np.arange(n) >= 9000}))
    assert_bit_equal(got, core_rows(n, alarm_at=9000))


def _bad_tables(table):
    good = table.text().split("\n")
    b_row = next(i for i, line in enumerate(good) if line.startswith("B "))
    p_row = next(i for i, line in enumerate(good) if line.startswith("P "))
    e_row = next(i for i, line in enumerate(good) if line.startswith("E "))

    def change(i, text):
        rows = list(good)
        rows[i] = text
        return "\n".join(rows)

    nan = _hex(math.nan)
    return {
        "header": ("dobguard-nc-path 3\n" + "\n".join(good[1:]), ":1: not a path table"),
        "tool": (change(b_row, " ".join(good[b_row].split()[:4] + ["9"] + good[b_row].split()[5:])),
                 f":{b_row + 1}: tool 9 is not 0 to 8"),
        "a version 1 row": (change(b_row, " ".join(good[b_row].split()[:4] + good[b_row].split()[5:-1])),
                            f":{b_row + 1}: not a row of the table here"),
        "malformed number": (change(1, "S 00 " + " ".join(good[1].split()[2:])), ":2: a malformed number"),
        "double space": (change(1, good[1].replace(" ", "  ", 1)), ":2: not a row of the table here"),
        "upper-case hex": (change(1, good[1].upper()), ":2: a malformed number"),
        "kind": (change(b_row, "B 9" + good[b_row][3:]), f":{b_row + 1}: kind, line or cutting out of range"),
        "plus sign": (change(b_row, "B +1" + good[b_row][3:]), f":{b_row + 1}: a malformed number"),
        "block index": (change(p_row, " ".join(good[p_row].split()[:2] + ["4000"] + good[p_row].split()[3:])),
                        f":{p_row + 1}: block 4000 is not in the table"),
        "time order": (change(p_row + 1, " ".join(["P", _hex(-1.0)] + good[p_row + 1].split()[2:])),
                       f":{p_row + 2}: phase time does not increase"),
        "row after end": ("\n".join(good[:e_row + 1] + [good[b_row]]) + "\n", f":{e_row + 2}: a row after the end row E"),
        "no end": ("\n".join(good[:e_row]) + "\n", ": the table has no end row E"),
        "empty line": (change(b_row, ""), f":{b_row + 1}: not a row of the table here"),
        "long line": (change(b_row, good[b_row] + " 0" * 200), f":{b_row + 1}: a line longer than 500 characters"),
        "not finite": (change(p_row, " ".join(good[p_row].split()[:3] + [nan] + good[p_row].split()[4:])),
                       ": a number of the table is not finite"),
        "end before phase": (change(e_row, " ".join(["E", _hex(-1.0)] + good[e_row].split()[2:])),
                             f":{e_row + 1}: the end time is before the last phase"),
    }


def test_a_malformed_table_is_refused_with_the_same_words_by_the_core_and_the_c_reader(native_nc, table, tmp_path):
    cases = _bad_tables(table)
    for name, (text, words) in cases.items():
        path = tmp_path / f"{name.replace(' ', '_')}.path"
        path.write_text(text)
        with pytest.raises(TableError) as core:
            NcProgram(path_table=str(path))
        assert str(core.value).startswith(f"{path}{words}"), (name, str(core.value))
        for version in (2, 3):
            with FmuInstance(native_nc[version], "bad") as inst:
                with pytest.raises(FmuError) as fmu:
                    inst.initialize({"path_table": str(path)})
            assert str(core.value) in str(fmu.value), (name, version, str(fmu.value))
    with pytest.raises(TableError, match="path_table: file not found: 'nowhere.path'"):
        NcProgram(path_table="nowhere.path")
    with FmuInstance(native_nc[2], "missing") as inst:
        with pytest.raises(FmuError, match="path_table: file not found: 'nowhere.path'"):
            inst.initialize({"path_table": "nowhere.path"})


def _fnv1a(data: bytes) -> int:
    h = 0xcbf29ce484222325
    for byte in data:
        h = ((h ^ byte) * 0x100000001b3) & 0xFFFFFFFFFFFFFFFF
    return h


def test_a_native_state_continues_the_run_and_a_forged_one_is_refused_naming_the_field(native_nc):
    """The serialized state ends with the model's state (…, h, start_delay, start_time, n) and the
    checksum: a copy restores into another instance and continues bit for bit; n forged and the
    checksum resealed is refused naming it, and so is a phase's block index."""
    with FmuInstance(native_nc[2], "a") as a, FmuInstance(native_nc[2], "b") as b:
        for inst in (a, b):
            inst.initialize({})
        vr = a.vr_array(NC_OUTPUTS_REAL)
        buf = (__import__("ctypes").c_double * len(NC_OUTPUTS_REAL))()
        t = 0.0
        for k in range(3000):
            a.fmu.doStep(k * H, H)
        t = 3000 * H
        blob = bytes(a.fmu.serializeFMUstate(a.fmu.getFMUstate()))
        # the state's tail: h, start_delay, start_time, played, held and stop, n, then the checksum
        assert struct.unpack("<q", blob[-16:-8])[0] == 3000 and struct.unpack("<d", blob[-56:-48])[0] == H
        assert struct.unpack("<q", blob[-32:-24])[0] == 3000  # played: no alarm, no hold
        state = b.fmu.deSerializeFMUstate(blob)
        b.fmu.setFMUstate(state)
        for inst in (a, b):
            for k in range(500):
                inst.fmu.doStep(t + k * H, H)
        outs = []
        for inst in (a, b):
            inst.raw_get_real(inst.c, vr, len(NC_OUTPUTS_REAL), buf)
            outs.append(tuple(buf))
        assert outs[0] == outs[1]

        def forged(offset, fmt, value):
            data = bytearray(blob)
            data[offset:offset + struct.calcsize(fmt)] = struct.pack(fmt, value)
            data[-8:] = struct.pack("<Q", _fnv1a(bytes(data[:-8])))
            return bytes(data)

        phase_block_0 = len(blob) - 56 - 4 * 8192
        for data, words in ((forged(len(blob) - 16, "<q", -5), "NC state: n = -5 is outside [0, 9007199254740992]"),
                            (forged(phase_block_0, "<i", 5000), "NC state: phase_block = 5000 is outside [0, 19]"),
                            (forged(len(blob) - 32, "<q", 3001), "NC state: played = 3001 is outside [0, 3000]"),
                            (forged(len(blob) - 24, "<i", 2), "NC state: held = 2 is outside [0, 1]")):
            b.messages.clear()
            with pytest.raises(Exception):
                b.fmu.deSerializeFMUstate(data)
            assert any(words in m for m in b.messages), b.messages


# ------------------------------------------------------------------ the NC drives the axes
def test_the_nc_drives_three_axes_along_the_program():
    """The NC's references into three plants (x and y as the paper's x, z with gravity), as the machine's
    drives take them: each axis follows within 10 um during the whole program (6.8, 4.1 and 6.3 um
    measured), and ends on the program's end point within a count or so."""
    table = example_tables()["pocket_drill.path"]
    nc = NcProgram(table=table)
    axes = {a: BallScrewAxis(preset="z" if a == "z" else "x", reference_source=1, start_position=table.start[i],
                             end_position=table.start[i] + 0.1)
            for i, a in enumerate("xyz")}
    for a, ax in axes.items():
        ax.position_command, ax.velocity_command, ax.acceleration_command = (
            getattr(nc, f"position_{a}"), getattr(nc, f"velocity_{a}"), getattr(nc, f"acceleration_{a}"))
        ax.reset()
    n = int((table.end_time + 0.1) / H)
    worst = {a: 0.0 for a in axes}
    for _ in range(n):
        for a, ax in axes.items():
            ax.position_command = getattr(nc, f"position_{a}")
            ax.velocity_command = getattr(nc, f"velocity_{a}")
            ax.acceleration_command = getattr(nc, f"acceleration_{a}")
        nc.step()
        for a, ax in axes.items():
            ax.step()
            worst[a] = max(worst[a], abs(ax.position_true - ax.position_reference))
    assert max(worst.values()) < 10e-6, worst
    for i, a in enumerate("xyz"):
        assert axes[a].position_true == pytest.approx(table.end[i], abs=2e-6)


ASAN_SCRIPT = r"""
import ctypes, random, sys
from dobguard.fmi.fmurun import FmuInstance, run_nc_fmu
path, tables = sys.argv[1], sys.argv[2:]
inst = FmuInstance(path, "asan")
run_nc_fmu(inst, 93000)  # the whole example program
for t in tables:
    try:
        run_nc_fmu(inst, 50, {"path_table": t})
    except Exception as exc:
        assert "not initialized" in str(exc) or "path_table" in str(exc) or ".path" in str(exc), exc
f = inst.fmu._functions
rng = random.Random(3)
inst.fmu.reset()
run_nc_fmu(inst, 2000)
for k in range(100):
    state = inst.fmu.getFMUstate()
    blob = bytearray(inst.fmu.serializeFMUstate(state))
    if k % 2:
        blob[rng.randrange(len(blob))] ^= 1 << rng.randrange(8)
    buf = (ctypes.c_char * len(blob)).from_buffer_copy(bytes(blob))
    other = ctypes.c_void_p()
    truncated = k % 3 == 2
    status = f["fmi2DeSerializeFMUstate"](inst.c, buf, len(blob) - truncated, ctypes.byref(other))
    assert status == (3 if k % 2 or truncated else 0), (k, status)
    if status == 0:
        assert f["fmi2SetFMUstate"](inst.c, other) == 0
        f["fmi2FreeFMUstate"](inst.c, ctypes.byref(other))
    inst.fmu.reset()
    run_nc_fmu(inst, 5)
    inst.fmu.freeFMUstate(state)
inst.close()
print("asan run done")
"""


def test_the_nc_core_and_its_table_reader_under_address_sanitizer(tmp_path, table):
    """The instrumented NC in a Python host (libasan preloaded): the whole program; every malformed table
    above, random bytes, a line of 100 kB, a table cut anywhere; 100 state round trips, half corrupted."""
    import os
    import subprocess
    import sys
    import zipfile

    from dobguard.fmi.nativebuild import SANITIZE, build_native

    libasan = subprocess.run(["gcc", "-print-file-name=libasan.so"], capture_output=True, text=True).stdout.strip()
    if not os.path.isfile(libasan):
        pytest.skip("libasan is not installed")
    fmu = build_native("NcProgram", 2, tmp_path, validate=False, extra_flags=SANITIZE, dest=tmp_path / "NcProgram.fmu")
    with zipfile.ZipFile(fmu) as z:
        lib = next(n for n in z.namelist() if n.endswith(".so"))
        z.extract(lib, tmp_path / "x")
    assert "__asan" in subprocess.run(["nm", "-D", str(tmp_path / "x" / lib)], capture_output=True, text=True).stdout
    rng = np.random.default_rng(7)
    good = table.text().encode()
    datas = [t.encode() for t, _ in _bad_tables(table).values()]
    datas += [rng.integers(0, 256, 5000, dtype=np.uint8).tobytes(), HEADER.encode() + b"\n" + b"S" * 100000,
              b"", good[:1000], good[:-30], good.replace(b" ", b"\x00", 3)]
    files = []
    for i, data in enumerate(datas):
        path = tmp_path / f"t{i}.path"
        path.write_bytes(data)
        files.append(str(path))
    env = {**os.environ, "LD_PRELOAD": libasan, "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=1",
           "UBSAN_OPTIONS": "halt_on_error=1"}
    run = subprocess.run([sys.executable, "-c", ASAN_SCRIPT, str(fmu), *files], capture_output=True, text=True,
                         env=env, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "asan run done" in run.stdout
    assert "runtime error" not in run.stderr
