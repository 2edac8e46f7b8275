"""Trace reading, replay and identification (issue 6)."""

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from ballscrew_axis import BallScrewAxis
from collision_estimator import CollisionEstimator
from dobguard.traces.replay import identify, replay
from dobguard.traces.reader import TraceError, TraceSpec, iter_trace, read_trace

H = 0.000125
ROOT = Path(__file__).resolve().parent.parent


def write_trace(path, t, cur, pos, header="time,current_ref,position", fmt="%.17g"):
    with open(path, "w") as fh:
        fh.write(header + "\n")
        np.savetxt(fh, np.column_stack([t, cur, pos]), delimiter=",", fmt=fmt)
    return path


def plant_trace(path, duration=8.0, **plant):
    """A reciprocating plant trace (forward at 50 m/min, back at 15 m/min, 10 screw revolutions)."""
    kw = dict(reciprocate=True, end_position=0.16, dwell_time=0.02, return_feed_rate=0.25)
    kw.update(plant)
    ax = BallScrewAxis(**kw)
    r = ax.simulate(int(round(duration / H)))
    write_trace(path, r["time"], r["current_ref"], r["position"])
    return ax, r


X_MISMATCH = dict(screw_inertia=1.3e-3, damping=800.0, coulomb=130.0, stiction=150.0)  # Ma 255.5 vs 227
Z_AXIS = dict(mass_stage=175.0, screw_inertia=205 * (0.016 / (2 * math.pi)) ** 2, damping=1968.0, coulomb=229.2,
              stiction=280.0, gravity=9.80665, start_position=0.0, end_position=-0.16, noise_force_std=205.0)


@pytest.mark.parametrize("seed", [1, 2])
def test_identification_recovers_mismatched_x_parameters(tmp_path, seed):
    ax, r = plant_trace(tmp_path / "x.csv", seed=seed, **X_MISMATCH)
    idn = identify(TraceSpec(tmp_path / "x.csv"), preset="x")
    assert idn.mass_total == pytest.approx(ax.mass_total, rel=0.02)
    assert idn.damping == pytest.approx(800.0, rel=0.10)
    assert idn.coulomb == pytest.approx(130.0, rel=0.10)
    # The identified model lowers the idle estimate's mean and spread against the paper's nominal one.
    nominal = CollisionEstimator(preset="x").run(r["current_ref"], r["position"])
    fitted = CollisionEstimator(preset="x", **idn.parameters()).run(r["current_ref"], r["position"])
    moving = np.abs(nominal.velocity) > 0.2
    assert abs(fitted.force_collision[moving].mean()) < abs(nominal.force_collision[moving].mean()) + 0.5
    assert fitted.force_collision[moving].std() < 0.7 * nominal.force_collision[moving].std()


def test_identification_recovers_gravity_on_the_z_axis(tmp_path):
    ax, _ = plant_trace(tmp_path / "z.csv", seed=3, **Z_AXIS)
    idn = identify(TraceSpec(tmp_path / "z.csv"), preset="z")
    assert idn.force_gravity == pytest.approx(ax.force_gravity, rel=0.02)
    assert idn.mass_total == pytest.approx(ax.mass_total, rel=0.02)
    assert idn.damping == pytest.approx(1968.0, rel=0.10) and idn.coulomb == pytest.approx(229.2, rel=0.10)
    assert idn.parameters()["gravity"] == pytest.approx(9.80665, rel=0.02)


def test_identification_warns_when_the_trace_cannot_determine_a_parameter(tmp_path):
    # One direction only: Coulomb and the constant force are not separable.
    ax = BallScrewAxis(end_position=0.5)
    r = ax.simulate(int(0.6 / H))
    write_trace(tmp_path / "one.csv", r["time"], r["current_ref"], r["position"])
    idn = identify(TraceSpec(tmp_path / "one.csv"))
    assert any("no velocity reversal" in w for w in idn.warnings)
    assert "force_gravity" not in idn.ci95 and idn.force_gravity == 0.0
    # One feed rate: viscous and Coulomb trade off.
    _, _ = plant_trace(tmp_path / "same.csv", duration=4.0, return_feed_rate=0.0)
    idn = identify(TraceSpec(tmp_path / "same.csv"))
    assert any("collinear" in w or "poorly determined" in w for w in idn.warnings)


def test_replay_equals_the_co_simulation(tmp_path, plant_fmu, estimator_fmu):
    from dobguard.bench.master import Bench
    from dobguard.bench.scenarios import get_scenario
    with Bench(plant_fmu, estimator_fmu) as bench:
        r = bench.run(get_scenario("drill_7mm_x"))
    write_trace(tmp_path / "bench.csv", r["time"], r["plant.current_ref"], r["plant.position"])
    spec = TraceSpec(tmp_path / "bench.csv", chunk_rows=1000)  # many chunks
    res = replay(spec, tmp_path / "out.csv")
    out = np.loadtxt(tmp_path / "out.csv", delimiter=",", skiprows=1)
    # The bench shows sample k's estimate one row later (published at t_k+1).
    np.testing.assert_array_equal(out[:-1, 4], r["estimator.force_collision"][1:])
    alarm = np.flatnonzero(r["estimator.collision"])
    assert len(res.detections) == 1 and res.detections[0].time == r["estimator.detection_time"][alarm[0]]
    # The FMU path gives the same numbers.
    fmu = replay(spec, tmp_path / "fmu.csv", use_fmu=True, fmu_path=estimator_fmu)
    np.testing.assert_array_equal(np.loadtxt(tmp_path / "fmu.csv", delimiter=",", skiprows=1), out)
    assert [d.time for d in fmu.detections] == [d.time for d in res.detections]


def test_unit_conversions_are_exact(tmp_path):
    ax = BallScrewAxis(impact="drill_7mm_x", reciprocate=True, end_position=0.32)
    r = ax.simulate(int(0.5 / H))
    t, cur, pos = r["time"], r["current_ref"], r["position"]
    ref = read_trace(write_trace(tmp_path / "si.csv", t, cur, pos))
    counts = np.rint(pos * ax.counts_per_meter).astype(np.int64)
    cases = {
        "counts": (dict(position_unit="counts", counts_per_rev=2 ** 20, lead=0.016), t, cur, counts, "%d"),
        "mm": (dict(position_unit="mm"), t, cur, pos * 1000.0, "%.17g"),
        "percent": (dict(current_unit="%", rated_current=12.5), t, cur / 12.5 * 100.0, pos, "%.17g"),
        "ms": (dict(time_unit="ms"), t * 1000.0, cur, pos, "%.17g"),
        "rad": (dict(position_unit="rad", lead=0.016), t, cur, pos * (2 * math.pi / 0.016), "%.17g"),
    }
    for name, (opts, tt, cc, pp, pfmt) in cases.items():
        path = tmp_path / f"{name}.csv"
        with open(path, "w") as fh:
            fh.write("time,current_ref,position\n")
            for a, b, c in zip(tt, cc, pp):
                fh.write(f"{float(a)!r},{float(b)!r},{pfmt % c}\n")
        got = read_trace(TraceSpec(path, **opts))
        if name == "counts":  # the encoder model's own operation: bit for bit
            np.testing.assert_array_equal(got["position"], ref["position"])
        for key in ("time", "current_ref", "position"):
            np.testing.assert_allclose(got[key], ref[key], rtol=1e-14, atol=1e-18, err_msg=f"{name}: {key}")


def test_fixed_sample_rate_without_time_column(tmp_path):
    path = tmp_path / "rate.csv"
    with open(path, "w") as fh:
        fh.write("current_ref,position\n")
        for k in range(100):
            fh.write(f"0.1,{k * 1e-6!r}\n")
    got = read_trace(TraceSpec(path, time_column=None, sample_rate=8000.0))
    np.testing.assert_array_equal(got["time"], np.arange(100) / 8000.0)


def good_rows(n=50):
    return [f"{k * H!r},0.5,{k * 1e-5!r}" for k in range(n)]


@pytest.mark.parametrize("mutate,match", [
    (lambda rows: ["time,current,position"] + rows, r"missing column\(s\) 'current_ref'"),
    (lambda rows: ["time,current_ref,position"] + rows[:10] + ["0.00125,abc,0.0001"] + rows[11:],
     r":12: column 'current_ref': not a number: 'abc'"),
    (lambda rows: ["time,current_ref,position"] + rows[:10] + [rows[9]] + rows[11:],
     r":12: column 'time': duplicated time stamp"),
    (lambda rows: ["time,current_ref,position"] + rows[:10] + [rows[5]] + rows[11:],
     r":12: column 'time': non-monotonic time stamp"),
    (lambda rows: ["time,current_ref,position"] + rows[:10] + rows[12:], r":12: column 'time': gap: step 0.00037"),
    (lambda rows: ["time,current_ref,position"] + [f"{k * 1e-4!r},0.5,{k * 1e-5!r}" for k in range(50)],
     r":3: column 'time': sample rate: step 0.0001 s"),
    (lambda rows: ["time,current_ref,position"] + rows[:20] + [r.replace(",0.5,", ",nan,") for r in rows[20:24]]
     + rows[24:], r":22: column 'current_ref': nan \(4 non-finite row\(s\) from here\)"),
    (lambda rows: ["time,current_ref,position"] + [f"{k * H!r},0.5,{k * 0.104!r}" for k in range(50)],
     r":3: column 'position': position jump of 0.104 m in one sample exceeds what 50 m/min allows"),
    (lambda rows: ["time,current_ref,position"] + rows[:5] + ["0.000625,0.5"] + rows[6:], r":7: expected 3 cells separated by ',', got 2"),
])
def test_bad_input_names_file_line_and_column(tmp_path, mutate, match):
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(mutate(good_rows())) + "\n")
    with pytest.raises(TraceError, match=match):
        list(iter_trace(TraceSpec(path)))


def _later_chunk_cases():
    """Errors in the third chunk of 16 rows: at its first row (the sample before it is in the
    previous chunk) and inside it; data row r is on line r + 2."""
    def with_time(rows, r, t):
        rows = list(rows)
        rows[r] = f"{t!r}," + rows[r].split(",", 1)[1]
        return rows
    def jump(rows, r):
        rows = list(rows)
        t, c, p = rows[r].split(",")
        rows[r] = f"{t},{c},{float(p) + 0.5!r}"
        return rows
    g = good_rows(60)
    return [
        (with_time(g, 32, 31 * H), r":34: column 'time': duplicated time stamp"),
        (with_time(g, 37, 30 * H), r":39: column 'time': non-monotonic time stamp"),
        (g[:32] + g[33:], r":34: column 'time': gap: step 0.00025\d* s, .* \(4000 Hz vs 8000 Hz\)"),
        (with_time(g, 40, 39 * H + 1.2 * H),
         r":42: column 'time': sample rate: step 0.000\d+ s, the estimator runs at 0.000125 s "
         r"\(6666.67 Hz vs 8000 Hz\)"),
        (jump(g, 32), r":34: column 'position': position jump of 0.50001 m"),
        (jump(g, 45), r":47: column 'position': position jump of 0.50001 m"),
    ]


def test_a_trace_needs_two_rows_and_two_are_enough(tmp_path):
    path = tmp_path / "short.csv"
    path.write_text("time,current_ref,position\n" + "\n".join(good_rows(2)) + "\n")
    assert read_trace(TraceSpec(path))["time"].size == 2
    path.write_text("time,current_ref,position\n" + "\n".join(good_rows(1)) + "\n")
    with pytest.raises(TraceError, match="needs at least 2 data rows, got 1"):
        read_trace(TraceSpec(path))


@pytest.mark.parametrize("name", ["current_column", "position_column", "time_unit", "current_unit",
                                  "position_unit"])
def test_only_the_time_column_may_be_none(tmp_path, name):
    with pytest.raises(TraceError, match=f"{name} must be a string, got None"):
        TraceSpec(tmp_path / "x.csv", **{name: None})
    assert TraceSpec(tmp_path / "x.csv", time_column=None, sample_rate=8000.0).time_column is None


def test_percent_current_needs_a_positive_rated_current(tmp_path):
    for rated in (None, 0.0, -10.0):
        with pytest.raises(TraceError, match="rated_current"):
            TraceSpec(tmp_path / "x.csv", current_unit="%", rated_current=rated)


def test_a_parquet_trace_error_names_its_row(tmp_path):
    """Rows counted from 0 across batches: a jump at row 1234 read in batches of 500."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    n = 2000
    pos = np.arange(n) * 1e-5
    pos[1234:] += 0.5
    pq.write_table(pa.table({"time": np.arange(n) * H, "current_ref": np.full(n, 0.5), "position": pos}),
                   tmp_path / "t.parquet")
    with pytest.raises(TraceError, match=r"t.parquet: row 1234: column 'position': position jump"):
        list(iter_trace(TraceSpec(tmp_path / "t.parquet", chunk_rows=500)))
    with pytest.raises(TraceError, match=r"t.parquet: row 1234: column 'position': position jump"):
        list(iter_trace(TraceSpec(tmp_path / "t.parquet", chunk_rows=1234)))   # the first row of a batch


def test_the_smallest_chunk_is_two_rows(tmp_path):
    path = tmp_path / "two.csv"
    path.write_text("time,current_ref,position\n" + "\n".join(good_rows(7)) + "\n")
    assert [c.time.size for c in iter_trace(TraceSpec(path, chunk_rows=2))] == [2, 2, 2, 1]
    with pytest.raises(TraceError, match="chunk_rows"):
        TraceSpec(path, chunk_rows=1)


@pytest.mark.parametrize("case", range(6))
def test_errors_in_a_later_chunk_name_their_own_line(tmp_path, case):
    rows, match = _later_chunk_cases()[case]
    path = tmp_path / "late.csv"
    path.write_text("time,current_ref,position\n" + "\n".join(rows) + "\n")
    with pytest.raises(TraceError, match=match):
        list(iter_trace(TraceSpec(path, chunk_rows=16)))


def test_nothing_written_before_a_bad_chunk_is_lost(tmp_path):
    rows = good_rows(5000)
    rows[4500] = rows[4500].replace(",0.5,", ",oops,")
    path = tmp_path / "late.csv"
    path.write_text("time,current_ref,position\n" + "\n".join(rows) + "\n")
    with pytest.raises(TraceError, match=r":4502: column 'current_ref'"):
        replay(TraceSpec(path, chunk_rows=1000), tmp_path / "out.csv")
    out = np.loadtxt(tmp_path / "out.csv", delimiter=",", skiprows=1)
    assert out.shape[0] == 4000  # the four chunks before the bad one


def test_parquet_equals_csv(tmp_path):
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq
    ax = BallScrewAxis(impact="drill_7mm_x")
    r = ax.simulate(int(0.5 / H))
    write_trace(tmp_path / "t.csv", r["time"], r["current_ref"], r["position"])
    pq.write_table(pa.table({"time": r["time"], "current_ref": r["current_ref"], "position": r["position"]}),
                   tmp_path / "t.parquet")
    a = replay(TraceSpec(tmp_path / "t.csv"), tmp_path / "a.parquet")
    b = replay(TraceSpec(tmp_path / "t.parquet", chunk_rows=777), tmp_path / "b.parquet")
    ta, tb = pq.read_table(tmp_path / "a.parquet"), pq.read_table(tmp_path / "b.parquet")
    assert ta.equals(tb) and [d.time for d in a.detections] == [d.time for d in b.detections]


def test_toml_spec_and_the_shipped_example(tmp_path):
    from dobguard.replication.examples import make_example_trace
    spec = TraceSpec.from_toml(ROOT / "dobguard" / "data" / "example_trace_x.toml")
    res = replay(spec, tmp_path / "ex.csv")
    assert len(res.detections) == 1 and res.detections[0].peak_force > 900
    idn = identify(spec)
    assert idn.mass_total == pytest.approx(227.0, rel=0.02)
    # The shipped file is what the generator writes.
    regenerated = make_example_trace(tmp_path / "example_trace_x.csv")
    assert regenerated.read_bytes() == (ROOT / "dobguard" / "data" / "example_trace_x.csv").read_bytes()
    bad = tmp_path / "bad.toml"
    bad.write_text('path = "x.csv"\nposition_units = "mm"\n')
    with pytest.raises(TraceError, match="unknown key\\(s\\) position_units"):
        TraceSpec.from_toml(bad)


def _replay_memory(tmp_path, n):
    path = tmp_path / f"huge_{n}.csv"
    block = 500_000
    with open(path, "w") as fh:
        fh.write("time,current_ref,position\n")
        rng = np.random.default_rng(0)
        for k0 in range(0, n, block):
            k = np.arange(k0, min(n, k0 + block))
            np.savetxt(fh, np.column_stack([k * H, 2.0 + rng.normal(0, 0.3, k.size), np.abs(k % 16000 - 8000) * 1e-4]),
                       delimiter=",", fmt=["%.6f", "%.5f", "%.6f"])
    code = textwrap.dedent(f"""
        import resource
        import pyarrow as pa
        from dobguard.traces.replay import replay
        from dobguard.traces.reader import TraceSpec
        from collision_estimator import CollisionEstimator
        CollisionEstimator().run([0.0, 0.0], [0.0, 0.0])  # imports done: the baseline
        base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        res = replay(TraceSpec({str(path)!r}, rate_tolerance=0.05), {str(tmp_path / 'huge_out.csv')!r})
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        print(res.rows, (peak - base) / 1024, pa.default_memory_pool().max_memory() / 2**20)
        """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    rows, growth_mib, arrow_mib = out.stdout.split()
    assert int(rows) == n
    return float(growth_mib), float(arrow_mib)


def test_huge_trace_has_bounded_memory(tmp_path):
    """Peak RSS growth is set by the chunk (2^17 rows) and the reader's read-ahead (Arrow's pool:
    blocks of 1 MiB, a few dozen ahead at most), not the file: 1 M and 3 M rows grow alike, well
    below the 240 MB that 3 M rows' input and output numbers alone would take in memory."""
    (small, _), (large, arrow) = _replay_memory(tmp_path, 1_000_000), _replay_memory(tmp_path, 3_000_000)
    assert large < 120.0 and arrow < 48.0
    assert large < small + 20.0


# ------------------------------------------------- trace formats CNCs export (issue 21, item 2)
def _reference_rows(n=40, h=0.000125):
    t = np.arange(n) * h
    return t.tolist(), (0.5 + 0.01 * np.sin(np.arange(n))).tolist(), (0.1 + 1e-5 * np.arange(n)).tolist()


def _write(path, text, encoding="utf-8"):
    path.write_bytes(text.encode(encoding))
    return path


@pytest.mark.parametrize("pyarrow_reader", [True, False], ids=("pyarrow", "numpy"))
@pytest.mark.parametrize("kind", ["semicolon", "decimal_comma", "bom", "comments", "tab"])
def test_the_formats_cnc_exports_write_read_as_the_plain_csv(tmp_path, monkeypatch, kind, pyarrow_reader):
    from dobguard.traces import reader
    from dobguard.traces.reader import TraceSpec, read_trace

    if not pyarrow_reader:
        monkeypatch.setitem(__import__("sys").modules, "pyarrow", None)
    t, c, p = _reference_rows()
    rows = [(f"{a!r}", f"{b!r}", f"{x!r}") for a, b, x in zip(t, c, p)]
    plain = _write(tmp_path / "plain.csv", "time,current_ref,position\n" + "".join(",".join(r) + "\n" for r in rows))
    opts = {}
    if kind == "semicolon":
        text = "time;current_ref;position\n" + "".join(";".join(r) + "\n" for r in rows)
    elif kind == "decimal_comma":
        text = "time;current_ref;position\n" + "".join(";".join(x.replace(".", ",") for x in r) + "\n" for r in rows)
        opts["decimal"] = ","
    elif kind == "bom":
        text = "\ufefftime,current_ref,position\n" + "".join(",".join(r) + "\n" for r in rows)
    elif kind == "comments":
        text = ("# exported by the NC, axis X\n\n#  units: s, A, m\ntime,current_ref,position\n"
                + "".join(",".join(r) + "\n" + ("# a marker\n" if i == 10 else "") for i, r in enumerate(rows)))
    else:
        text = "time\tcurrent_ref\tposition\n" + "".join("\t".join(r) + "\n" for r in rows)
    got = read_trace(TraceSpec(path=_write(tmp_path / f"{kind}.csv", text), **opts))
    ref = read_trace(TraceSpec(path=plain))
    for k in ("time", "current_ref", "position"):
        assert got[k].tobytes() == ref[k].tobytes(), k
    assert reader  # the module under test


@pytest.mark.parametrize("pyarrow_reader", [True, False], ids=("pyarrow", "numpy"))
def test_cnc_format_errors_name_the_line_and_what_was_seen(tmp_path, monkeypatch, pyarrow_reader):
    from dobguard.traces.reader import TraceError, TraceSpec, read_trace

    if not pyarrow_reader:
        monkeypatch.setitem(__import__("sys").modules, "pyarrow", None)
    empty = _write(tmp_path / "empty.csv", "")
    with pytest.raises(TraceError, match="the file is empty"):
        read_trace(TraceSpec(path=empty))
    only_comments = _write(tmp_path / "c.csv", "# nothing\n\n")
    with pytest.raises(TraceError, match="the file is empty .*comment lines"):
        read_trace(TraceSpec(path=only_comments))
    semi = _write(tmp_path / "s.csv", "zeit;strom;lage\n0;1;2\n")
    with pytest.raises(TraceError) as exc:
        read_trace(TraceSpec(path=semi))
    assert "the file has 'zeit', 'strom', 'lage' (cells separated by ';'" in str(exc.value)
    comma = _write(tmp_path / "k.csv", "time;current_ref;position\n0;0,5;0,1\n0,000125;0,5;0,1\n")
    with pytest.raises(TraceError) as exc:
        read_trace(TraceSpec(path=comma))
    assert f"{comma}:2: column 'current_ref': not a number: '0,5' (a decimal comma? give --decimal ,)" in str(exc.value)
    with pytest.raises(TraceError, match="decimal ',' needs another delimiter"):
        TraceSpec(path=comma, decimal=",", delimiter=",")
    one = _write(tmp_path / "one.csv", "time current_ref position\n0 0 0\n")
    with pytest.raises(TraceError, match="one.csv:1: the header line .* has none of the delimiters"):
        read_trace(TraceSpec(path=one))


def test_a_bom_header_maps_by_its_plain_name_from_the_command_line(tmp_path, capsys):
    from dobguard.cli import main as cli

    t, c, p = _reference_rows(n=800)
    path = _write(tmp_path / "bom.csv", "\ufeffzeit;strom;lage\n" + "".join(
        f"{a!r};{b!r};{x!r}\n".replace(".", ",") for a, b, x in zip(t, c, p)))
    assert cli(["replay", str(path), "--time-column", "zeit", "--current-column", "strom", "--position-column",
                "lage", "--decimal", ",", "--out", str(tmp_path / "r.csv")]) == 0
    assert "Traceback" not in capsys.readouterr().err


@pytest.mark.parametrize("unit,scale,extra", [("mA", 1000.0, {}), ("permille", 100.0, {"rated_current": 10.0}),
                                              ("%", 10.0, {"rated_current": 10.0}),
                                              ("Nm", 1.2, {"torque_constant": 1.2})])
def test_the_current_units_servo_tools_log_convert_to_amperes(tmp_path, unit, scale, extra):
    """A current of c A logged as c*scale in the unit: mA, permille or percent of the rated current,
    or a torque with the torque constant; all read as the same amperes (to rounding)."""
    from dobguard.traces.reader import TraceSpec, read_trace

    t, c, p = _reference_rows()
    plain = _write(tmp_path / "a.csv", "time,current_ref,position\n" + "".join(
        f"{a!r},{b!r},{x!r}\n" for a, b, x in zip(t, c, p)))
    other = _write(tmp_path / "u.csv", "time,current_ref,position\n" + "".join(
        f"{a!r},{b * scale!r},{x!r}\n" for a, b, x in zip(t, c, p)))
    got = read_trace(TraceSpec(path=other, current_unit=unit, **extra))["current_ref"]
    np.testing.assert_allclose(got, read_trace(TraceSpec(path=plain))["current_ref"], rtol=1e-14)


def test_a_current_in_milliamperes_read_as_amperes_is_caught(tmp_path, capsys):
    """The mistake of the issue: a trace in mA replayed as A gave a 1.9 MN estimate and exit 0."""
    from dobguard.cli import main as cli

    t, c, p = _reference_rows(n=100)
    path = _write(tmp_path / "ma.csv", "time,current_ref,position\n" + "".join(
        f"{a!r},{b * 1000.0 + 2000.0!r},{x!r}\n" for a, b, x in zip(t, c, p)))
    assert cli(["replay", str(path), "--out", str(tmp_path / "r.csv")]) == 2
    err = capsys.readouterr().err
    assert f"{path}:2: column 'current_ref': a current of 2500 A exceeds what a feed drive gives (1000 A)" in err
    assert "--current-unit mA" in err
    assert cli(["replay", str(path), "--current-unit", "mA", "--out", str(tmp_path / "r.csv")]) == 0
    with pytest.raises(Exception, match="'Nm' needs torque_constant"):
        from dobguard.traces.reader import TraceSpec
        TraceSpec(path=path, current_unit="Nm")
