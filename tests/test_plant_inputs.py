"""The plant driven from outside: an NC's position, velocity and acceleration commands
(``reference_source = 1``) and a contact force computed elsewhere (``force_external``).

References: the built-in move replayed through the commands is the same run bit for bit; an
external force equals the impact step it stands for, bit for bit; the steady-state current
under a constant external force is F / kf (the velocity loop's integrator); the C twin (FMI 2
and 3) and the pythonfmu FMU are the Python core's bits with the inputs a host sets per step,
and a bad input is refused naming it."""

import math

import numpy as np
import pytest

from ballscrew_axis import BallScrewAxis
from ballscrew_axis.core import ParameterError
from dobguard.fmi.fmurun import PLANT_OUTPUTS_BOOL, PLANT_OUTPUTS_REAL, FmuError, FmuInstance, run_plant_fmu

OUTPUTS = ("time",) + PLANT_OUTPUTS_REAL + PLANT_OUTPUTS_BOOL
COMMANDS = ("position_command", "velocity_command", "acceleration_command")


def columns(result):
    return np.column_stack([np.asarray(result[k], dtype=float) for k in OUTPUTS])


def assert_bit_equal(got, ref):
    if got.tobytes() != ref.tobytes():
        row, col = np.argwhere((got != ref) | (np.signbit(got) != np.signbit(ref)))[0]
        raise AssertionError(f"first difference at sample {row}, {OUTPUTS[col]}: {got[row, col]!r} vs {ref[row, col]!r}")


def builtin_commands(params, n):
    """The built-in move's reference at samples 0..n (what the drive computes at each sample)."""
    ref = BallScrewAxis(**params)
    return np.array([ref.reference(ref.start_time + k * ref.h) for k in range(n + 1)])


def core_run(n, params, inputs, stop=None):
    """The core with the inputs' value 0 at reset and value k + 1 during step k (run_plant_fmu's convention)."""
    ax = BallScrewAxis(**params)
    for name, x in inputs.items():
        setattr(ax, name, float(x[0]))
    ax.reset()
    return columns(ax.simulate(n, stop, inputs={k: x[1:] for k, x in inputs.items()}))


# ------------------------------------------------------------------ the core
@pytest.mark.parametrize("params", [dict(end_position=0.05), dict(preset="z", end_position=-0.04),
                                    dict(reciprocate=True, end_position=0.01, dwell_time=0.01),
                                    dict(two_mass=True, substeps=8, end_position=0.02)],
                         ids=["x", "z_down", "reciprocating", "two_mass"])
def test_the_builtin_move_replayed_as_commands_is_the_same_run(params):
    """The drive computes sample k+1's current from the reference at t_k+1: commands held over step k
    with that reference give the built-in move's run, every output bit for bit."""
    n = 3000
    cmd = builtin_commands(params, n)
    ref = columns(BallScrewAxis(**params).simulate(n))
    got = core_run(n, {**params, "reference_source": 1}, dict(zip(COMMANDS, cmd.T)))
    assert_bit_equal(got, ref)
    assert np.ptp(ref[:, 1 + PLANT_OUTPUTS_REAL.index("position")]) > 0.009  # it moved
    # one sample late is not the same run (the test sees the timing)
    late = core_run(n, {**params, "reference_source": 1}, dict(zip(COMMANDS, np.vstack([cmd[:1], cmd[:-1]]).T)))
    assert late.tobytes() != ref.tobytes()


def test_without_the_parameter_the_commands_are_ignored():
    n = 800
    ref = columns(BallScrewAxis().simulate(n))
    got = core_run(n, {}, {"position_command": np.full(n + 1, 0.3), "velocity_command": np.full(n + 1, 0.5)})
    assert_bit_equal(got, ref)


def test_an_external_force_is_the_impact_step_it_stands_for():
    """A step of 800 N from sample 1600 as the input equals impact_type 4 with its onset just
    before that sample: the same force in every substep, so every output bit for bit, except the
    truth at the step's own instant t_1600 (the impact's value at that instant, 800 N; the input's
    the force held over the step that ends there, 0)."""
    n, k0, peak = 2400, 1600, 800.0
    h = 0.000125
    step = columns(BallScrewAxis(impact_type=4, impact_peak=peak, impact_onset=k0 * h - 1e-9).simulate(n))
    force = np.where(np.arange(n + 1) > k0, peak, 0.0)  # value k + 1 is held over step k: from step k0 on
    got = core_run(n, {}, {"force_external": force})
    truth = [1 + PLANT_OUTPUTS_REAL.index("force_collision_true"),
             1 + len(PLANT_OUTPUTS_REAL) + PLANT_OUTPUTS_BOOL.index("contact")]
    assert list(step[k0, truth]) == [peak, 1.0] and list(got[k0, truth]) == [0.0, 0.0]
    got[k0, truth] = step[k0, truth]
    assert_bit_equal(got, step)
    assert np.ptp(step[:, 1 + PLANT_OUTPUTS_REAL.index("current_ref")][k0:]) > 1.0  # the force moved the drive


def test_a_constant_external_force_is_carried_by_the_current_f_over_kf():
    """At cruise with no noise the velocity loop's integrator takes up a constant force: the current
    rises by F / kf (kf = 2 pi Kt / l), analytic, within 0.1 %."""
    params = dict(noise_force_std=0.0, ripple_amplitude=0.0, end_position=2.0)
    n, k0, f = 8000, 4000, 600.0
    force = np.where(np.arange(n + 1) > k0, f, 0.0)
    run = core_run(n, params, {"force_external": force})
    cur = run[:, 1 + PLANT_OUTPUTS_REAL.index("current_ref")]
    vel = run[:, 1 + PLANT_OUTPUTS_REAL.index("velocity_true")]
    assert np.all(np.abs(vel[3000:] - 50.0 / 60.0) < 0.01)  # cruising throughout
    kf = 2 * math.pi * 0.8 / 0.016
    rise = cur[7500:].mean() - cur[3500:4000].mean()
    assert rise == pytest.approx(f / kf, rel=1e-3)
    truth = run[:, 1 + PLANT_OUTPUTS_REAL.index("force_collision_true")]
    assert np.all(truth[k0 + 1:] == f) and np.all(truth[:k0 + 1] == 0.0)


def test_an_nc_ramp_is_followed_with_its_feed_forward_and_lags_v_over_kv_without():
    """A ramp to 0.2 m/s (a cosine acceleration pulse over 50 ms) commanded with its velocity and
    acceleration: the following error settles within a count or so (0.015 um each); the same
    positions without the feed-forward lag by v / Kv = 3.33 mm (P position loop over a PI
    velocity loop), analytic, within 0.1 %."""
    params = dict(reference_source=1, noise_force_std=0.0, ripple_amplitude=0.0)
    n, h, v, t_acc = 6000, 0.000125, 0.2, 0.05
    t = np.arange(n + 1) * h
    acc = np.where(t < t_acc, v * math.pi / (2 * t_acc) * np.sin(math.pi * t / t_acc), 0.0)
    vel = np.where(t < t_acc, v / 2 * (1 - np.cos(math.pi * t / t_acc)), v)
    pos = np.where(t < t_acc, v / 2 * (t - t_acc / math.pi * np.sin(math.pi * t / t_acc)), v * (t - t_acc / 2))
    count = 0.016 / 2 ** 20
    for ff in (1.0, 0.0):
        run = core_run(n, params, {"position_command": pos, "velocity_command": ff * vel,
                                   "acceleration_command": ff * acc})
        ref = run[:, 1 + PLANT_OUTPUTS_REAL.index("position_reference")]
        lag = pos - run[:, 1 + PLANT_OUTPUTS_REAL.index("position_true")]
        assert np.array_equal(ref, pos)  # the drive's reference at each sample is the command
        if ff:
            assert np.max(np.abs(lag)) < 5e-6 and np.max(np.abs(lag[4000:])) < 2 * count
        else:
            assert lag[5000:].mean() == pytest.approx(v / 60.0, rel=1e-3)


def test_a_stop_holds_the_axis_whatever_the_nc_commands():
    params = dict(reference_source=1, stop_category=2, noise_force_std=0.0)
    n, v, h = 3000, 0.3, 0.000125
    t = np.arange(n + 1) * h
    pos, vel = v * t, np.full(n + 1, v)  # a ramp from rest at once (the loop takes the jump)
    stop = np.zeros(n, bool)
    stop[1000:] = True
    run = core_run(n, params, {"position_command": pos, "velocity_command": vel}, stop=stop)
    stopped = run[:, 1 + len(PLANT_OUTPUTS_REAL) + PLANT_OUTPUTS_BOOL.index("stopped")]
    true = run[:, 1 + PLANT_OUTPUTS_REAL.index("position_true")]
    assert stopped[-1] == 1.0
    held = np.argmax(stopped > 0)
    assert np.ptp(true[held + 200:]) < 1e-6  # held while the commands run on
    assert pos[-1] - true[-1] > 0.05  # the commands went on 7 cm further


def test_reference_source_outside_its_values_is_refused_naming_it():
    with pytest.raises(ParameterError, match="reference_source"):
        BallScrewAxis(reference_source=2)


# ------------------------------------------------------------------ the FMUs
def nc_inputs(n, seed=7):
    """Commands an NC's interpolator would send (a smooth move with its velocity and acceleration), a
    contact force that rises, holds and drops, and a jump of the commands a host could send."""
    rng = np.random.default_rng(seed)
    h = 0.000125
    t = np.arange(n + 1) * h
    w = 2 * math.pi * 4.0
    pos = 0.01 * (1 - np.cos(w * t))
    vel = 0.01 * w * np.sin(w * t)
    acc = 0.01 * w * w * np.cos(w * t)
    pos[n // 2:] += 1e-4  # a step in the command
    force = np.clip(np.cumsum(rng.normal(0.0, 40.0, n + 1)), -1500.0, 1500.0)
    force[: n // 4] = 0.0
    return {"position_command": pos, "velocity_command": vel, "acceleration_command": acc, "force_external": force}


@pytest.mark.parametrize("version", (2, 3), ids=("fmi2", "fmi3"))
@pytest.mark.parametrize("params", [dict(reference_source=1), dict(reference_source=1, two_mass=True, substeps=8),
                                    dict(reference_source=0), dict(reference_source=1, impact_type=6,
                                                                   contact_position=0.015)],
                         ids=["nc", "nc_two_mass", "builtin_with_force", "nc_and_tool"])
def test_the_native_fmus_are_the_core_with_a_hosts_inputs(native_plant, version, params):
    n = 2000
    inputs = nc_inputs(n)
    ref = core_run(n, params, inputs)
    with FmuInstance(native_plant[version], "nc") as inst:
        got = columns(run_plant_fmu(inst, n, params, inputs=inputs))
    assert_bit_equal(got, ref)


def test_the_pythonfmu_fmu_is_the_core_with_a_hosts_inputs(plant_fmu):
    n, params = 600, dict(reference_source=1)
    inputs = nc_inputs(n, seed=3)
    inputs["force_external"][: n // 4] = 0.0
    with FmuInstance(plant_fmu, "nc") as inst:
        got = columns(run_plant_fmu(inst, n, params, inputs=inputs))
    assert_bit_equal(got, core_run(n, params, inputs))


@pytest.mark.parametrize("name, value, words", [("position_command", float("nan"), "input 'position_command' is nan"),
                                                ("force_external", float("inf"), "input 'force_external' is inf"),
                                                ("velocity_command", 150.0, "beyond its range")])
def test_a_bad_input_is_refused_naming_it_with_the_rows_before_kept(native_plant, plant_fmu, name, value, words):
    n = 40
    inputs = nc_inputs(n)
    inputs[name] = inputs[name].copy()
    inputs[name][21] = value  # during step 20
    for path in (native_plant[2], native_plant[3], plant_fmu):
        with FmuInstance(path, "bad") as inst:
            with pytest.raises(FmuError) as exc:
                run_plant_fmu(inst, n, dict(reference_source=1), inputs=inputs)
        assert words in str(exc.value) and name in str(exc.value), (path, str(exc.value))
        assert len(exc.value.partial) == 21  # rows 0..20: what was computed before is kept
