"""The ``dobguard`` command line: build, replicate (the main job), calibrate, run, study, replay, identify,
report, docs, demo."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _cmd_build(args) -> int:
    from .build import main
    return main(args.names + (["--dest", str(args.dest)] if args.dest else [])
                + (["--platforms", args.platforms] if args.platforms else []) + (["--prebuilt"] if args.prebuilt else []))


def _cmd_docs(args) -> int:
    from .fmi.docs import estimator_table, nc_table, plant_table, workspace_table
    print({"plant": plant_table, "nc": nc_table, "workspace": workspace_table}.get(args.component, estimator_table)())
    return 0


def _cmd_plan(args) -> int:
    from .machine.planner import MachineLimits
    from .machine.programs import offset_setup, plan_program

    program = shipped(args.program)
    setup = offset_setup(program, args.tool_offset_error, args.tool)
    table = plan_program(program, setup, MachineLimits(feed_override=args.feed_override))
    out = args.out if args.out is not None else Path(program).with_suffix(".path").name
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    table.write(out)
    if args.show:
        print(table.show(), end="")
    print(f"{program}: {len(table.blocks)} blocks, {table.end_time:.3f} s; path table: {out} "
          "(NcProgram's path_table)")
    return 0


def _cmd_machine(args) -> int:
    import tempfile

    from .machine.bench import MachineBench, write_rows
    from .machine.planner import MachineLimits
    from .machine.programs import crash_line, offset_setup, plan_program

    program = shipped(args.program)
    setup = offset_setup(program, args.tool_offset_error, args.tool)
    wrong = (args.rapid_line,) if args.rapid_line else ()
    table = plan_program(program, setup, MachineLimits(feed_override=args.feed_override), rapid_lines=wrong)
    duration = args.duration if args.duration is not None else round((table.end_time + 0.2) / 0.000125) * 0.000125
    monitor = _monitor(args)
    estimators = monitor.estimators(progress=True)  # a calibration not cached yet says so before the run
    with tempfile.TemporaryDirectory(prefix="dobguard_machine_") as tmp:
        path = Path(tmp) / "program.path"
        table.write(path)
        with MachineBench(build=args.build) as bench:
            run = bench.run(path, duration, seed=args.seed, stop=args.stop,
                            crash_line=args.rapid_line or crash_line(program), progress=args.progress,
                            tools=setup.tools, estimators=estimators)
    _print_machine_run(f"{program} ({len(table.blocks)} blocks, {duration:g} s, seed {args.seed}, stop "
                       f"{'on' if args.stop else 'off'}, {monitor.describe()}"
                       f"{f', tool offset {args.tool_offset_error * 1000:+g} mm' if args.tool_offset_error else ''})",
                       run)
    if args.out is not None:
        print(f"rows: {write_rows(run.rows, args.out)}")
    return 0


def _monitor_options(p) -> None:
    """The options that choose what watches each axis of the machine (:class:`dobguard.detection.monitor.Monitor`)."""
    p.add_argument("--detector", choices=["glr", "paper", "preset"], default="glr",
                   help="each axis's detector: glr = detector 1 at the budget (default), paper = the paper's rule at "
                        "the budget, preset = the paper's rule at 5 sigma (no calibration)")
    p.add_argument("--budget", type=float, default=1e-3,
                   help="false alarms per hour of idle feeding the calibration sets (default 0.001: one per 1000 h)")
    p.add_argument("--adapt", action="store_true", help="the estimators adapt their nominal model (adapt = 1)")


def _monitor(args):
    from .detection.monitor import Monitor

    return Monitor(detector=args.detector, budget=args.budget, adapt=args.adapt)


def _print_machine_run(title: str, run) -> None:
    s = run.summary()
    ms = (lambda t: "-" if t is None else f"{t:.6f} s")
    print(f"{title}:")
    print(f"  first contact {ms(s['first_contact'])}; crash {ms(s['crash'])}")
    for a, t in s["detections"].items():
        print(f"  estimator {a}: {'no alarm' if t is None else f'alarm at {t:.6f} s'}")
    late = "-" if s["latency"] is None else f"{s['latency'] * 1000:.3f} ms"
    print(f"  first detector {s['first_detector'] or '-'}, latency {late}; false alarm: {s['false_alarm']}")
    print(f"  peak contact force {s['peak_force']:.1f} N; tool broken: {s['tool_broken']}; holder contact: "
          f"{s['holder_contact']}; travel after the crash {s['travel_after_crash'] * 1000:.2f} mm")


def _cmd_machine_ssp(args) -> int:
    from .build import build_machine, machine_ssp_current
    from .fmi.builds import DIST
    from .machine.bench import write_rows
    from .machine.ssp import compare_result, machine_scenarios, run_machine_ssp

    ssp = args.ssp
    if args.write is not None:
        from .machine.bench import machine_fmus
        from .machine.ssp import write_machine_ssp

        ssp = write_machine_ssp(args.write, machine_fmus(args.build), default=args.bind)
        print(f"written: {ssp} (binds {args.bind}: a tool without a choice of set runs it)")
    elif ssp is None:
        ssp = DIST / "Machine.ssp"
        if not ssp.exists() or not machine_ssp_current(DIST, "native"):
            ssp, container = build_machine(DIST, None)
            print(f"written: {ssp}, {container}")
    if args.run is None and args.compare is None:
        print(f"{ssp}: parameter sets " + ", ".join(machine_scenarios()))
        return 0
    run = run_machine_ssp(ssp, args.run)
    _print_machine_run(f"{ssp} {args.run or '(its default parameter set)'} through FMPy", run)
    if args.out is not None:
        print(f"rows: {write_rows(run.rows, args.out)}")
    if args.compare is not None:
        report = compare_result(args.compare, run.rows)
        print(report.text())
        return 0 if report.equal else 1
    return 0


def _cmd_crashes(args) -> int:
    from .machine import crashes

    out = args.out if args.out is not None else Path("dist") / "machine"
    monitor = _monitor(args)
    estimators = monitor.estimators(progress=True)
    print(f"each axis: {monitor.describe()}")
    rows = crashes.crash_table(seeds=range(1, args.seeds + 1), build=args.build, estimators=estimators)
    sweep = crashes.offset_sweep(seeds=range(1, args.sweep_seeds + 1), build=args.build, estimators=estimators)
    files = crashes.write(rows, sweep, out)
    print(files["summary"].read_text(), end="")
    print(f"runs: {files['runs']}; figure: {files['figure']}")
    return 0


def _cmd_demo(args) -> int:
    from .replication.examples import estimator_demo

    r = estimator_demo(seed=args.seed, peak_force=args.peak_force)
    print("CollisionEstimator.fmu through FMPy: x axis, 50 m/min, half-sine 3 ms impact "
          f"of {r.peak_force_true:.0f} N at t = {r.contact_time * 1e3:.1f} ms (synthetic signals)")
    print(f"  idle sigma of force_collision     {r.idle_std:8.1f} N   (paper x: 81.3 N)")
    print(f"  peak estimated collision force    {r.peak_force_estimated:8.1f} N")
    if r.detection_time == r.detection_time:
        print(f"  detected at t = {r.detection_time * 1e3:.3f} ms, latency {r.latency * 1e3:.3f} ms "
              f"(threshold 391.8 N, 3 samples)")
    else:
        print("  not detected")
    print(f"  FMU vs core vectorized path: max |difference| {r.max_abs_core_difference:.3g} N")
    return 0


def _cmd_replicate(args) -> int:
    from .replication.paper import default_out, replicate, table
    from .replication.report import figures

    out = args.out or default_out()
    rep = replicate(out, seeds=range(1, args.seeds + 1), build=args.build)
    print()
    print(table(rep))
    print(f"\nbench time {rep.wall_time:.1f} s; results in {out}")
    for fig_dir in [None] + ([args.figures] if args.figures else []):
        paths = figures(out, fig_dir)
    print(f"figures: {', '.join(str(p) for p in paths)}")
    if args.no_detectors:
        return 0
    from .detection.detectors import compare, figure
    from .detection.detectors import table as detector_table

    det_out = Path(out) / "detectors"
    comp = compare(det_out, seeds=range(1, args.detector_seeds + 1), budget=args.budget, hours=args.budget_hours,
                   build=args.build)
    print()
    print(f"detectors at {args.budget:g} false alarms per hour, {args.detector_seeds} seeds:")
    print(detector_table(comp))
    pngs = [figure(comp, det_out / "fig9_latency_budget.png")]
    if args.figures:
        pngs.append(figure(comp, Path(args.figures) / "fig9_latency_budget.png"))
    print(f"\ncomparison time {comp.wall_time:.1f} s; results in {det_out}; figure: {', '.join(map(str, pngs))}")
    return 0


def _cmd_verify_budget(args) -> int:
    from .studies.verify import table, verify_budget

    axes = ["x", "z"] if args.axis == "both" else [args.axis]
    res = verify_budget(axes, hours=args.hours, out_dir=args.out or Path("dist") / "verify_budget",
                        calibrations=args.calibrations, task_hours=args.task_hours, scheduler=args.scheduler,
                        workers=args.workers, serial=args.serial, budget=args.budget)
    print(table(res))
    return 0


def _cmd_robustness(args) -> int:
    from .studies.robustness import MISMATCHES, robustness, table

    axes = ["x", "z"] if args.axis == "both" else [args.axis]
    rows = None
    if args.mismatch:
        rows = [m.strip() for m in args.mismatch.split(",")]
        unknown = [m for m in rows if m not in MISMATCHES]
        if unknown:
            raise ValueError(f"unknown mismatch {', '.join(unknown)}; known: {', '.join(MISMATCHES)}")
    if not args.no_motion:
        from .build import ensure_built
        from .fmi.builds import DIST

        ensure_built(DIST, args.build)
    res = robustness(axes, hours=args.hours, hours_fixed=args.hours_fixed, build=args.build,
                     out_dir=args.out or Path("dist") / "robustness", calibrations=args.calibrations,
                     task_hours=args.task_hours, mismatches=rows, motion=not args.no_motion,
                     drift_minutes=args.drift_minutes, scheduler=args.scheduler, workers=args.workers,
                     serial=args.serial, budget=args.budget)
    print(table(res))
    return 0


def _cmd_calibrate(args) -> int:
    import numpy as np

    from .detection.calibration import calibrate, cruise_samples, load_parameters, write_ssv

    nominal = load_parameters(args.parameters) if args.parameters else {}
    every = _host_every(args)
    if every > 1:  # how the estimator meets that host: its start values travel with the thresholds
        from .detection.hoststep import default_mode, mode_parameters

        args.host_mode = args.host_mode or default_mode(args.host_step, args.budget is not None)
        nominal.update(mode_parameters(args.host_mode, args.host_step))
    if args.adapt:
        nominal["adapt"] = 1
    if args.budget is not None:
        return _calibrate_budget(args, nominal)
    if args.trace or args.spec:
        from collision_estimator import CollisionEstimator
        from collision_estimator.core import host_view

        from .traces.reader import read_trace
        nominal.update(_gains(args))
        spec = _trace_spec(args)
        tr = read_trace(spec)
        est = CollisionEstimator(preset=args.axis, **nominal)
        # the trace is on its own grid (spec.sample_time); the estimator may run at the host's rate
        ep = est.params
        r = est.run(host_view(tr["current_ref"], every, spec.sample_time, ep.sample_time, ep.input_interpolation),
                    host_view(tr["position"], every, spec.sample_time, ep.sample_time, ep.input_interpolation))
        f = cruise_samples(r.velocity, r.force_collision, args.fraction)
        source = f"trace {args.trace or args.spec}"
    else:
        from .fmi.builds import DIST
        from .build import ensure_built
        from .bench.master import Bench
        from .bench.scenarios import PAPER_SCENARIOS
        from .detection.calibration import idle_estimates
        ensure_built(DIST, args.build)
        if args.seeds:
            seeds = [int(s) for s in args.seeds.split(",")]
        else:  # the DOB at a host's rate has fewer samples a run: as many runs more (above 1 ms)
            runs = 4 * max(1, every // 8) if every > 1 and getattr(args, "host_mode", None) == "rate" else 4
            seeds = list(range(1, runs + 1))
        with Bench(build=args.build) as bench:
            if every > 1:
                f = idle_estimates(bench, args.axis, seeds, None, args.host_step, nominal)
            else:
                segs = []
                for seed in seeds:
                    res = bench.run(PAPER_SCENARIOS[f"idle_{args.axis}"].with_seed(seed), nominal)
                    segs.append(cruise_samples(res["estimator.velocity"], res["estimator.force_collision"],
                                               args.fraction))
                f = np.concatenate(segs)
        source = f"bench idle_{args.axis}, seeds {seeds}"
    if every > 1:
        source += f", the estimator stepped every {args.host_step!r} s"
    cal = calibrate(f, k=args.k, consecutive=args.consecutive, axis=args.axis)
    cal.model = dict(nominal)  # the thresholds are forces of this model: they travel together
    cal.host_step = float(args.host_step) if every > 1 else 0.0
    from .fmi.builds import DIST
    out = Path(args.out or DIST / f"calibration_{args.axis}.json")
    cal.save(out)
    write_ssv(cal, out.with_suffix(".ssv"))
    print(f"calibration of the {args.axis} axis from {source}: {cal.samples} samples at high-speed feed")
    print(f"  mean {cal.mean:.1f} N, standard deviation {cal.std:.1f} N")
    for label, c in (("all samples", cal.chi2_all), (f"1 sample in {cal.decimation}", cal.chi2_decimated)):
        print(f"  chi-square ({label}): dof {c.dof}, statistic {c.statistic:.1f}, critical (0.05) "
              f"{c.critical:.1f} -> {'normal not rejected' if c.passed else 'normal rejected'}")
    print(f"  thresholds mu +- {cal.k:g} sigma: {cal.threshold:.1f} N / {cal.threshold_lower:.1f} N, "
          f"{cal.consecutive} successive samples")
    print(f"  false alarms per hour of idle feeding: {cal.false_alarms_per_hour:.3g} (measured autocorrelation, "
          f"rho_1 = {cal.autocorrelation[1]:.3f}); {cal.false_alarms_per_hour_ar1:.3g} (first-order process); "
          f"{cal.false_alarms_per_hour_independent:.3g} (independent samples, the paper's argument)")
    for ch in cal.check:
        print(f"    check at mu +- {ch['k']:g} sigma: counted {ch['counted']}, predicted {ch['predicted']:.1f}, "
              f"independence would predict {ch['independent']:.3g}")
    print(f"  written: {out} and {out.with_suffix('.ssv')} (start values {', '.join(cal.parameters())})")
    return 0


def _host_every(args) -> int:
    """Samples per host step of ``--host-step`` (1 without it); ScenarioError if not a whole multiple."""
    from .bench.scenarios import ScenarioError, samples_per_step

    if args.host_step is None:
        return 1
    try:
        return samples_per_step(args.host_step)
    except ScenarioError as exc:
        raise ScenarioError(f"--host-step: {exc}") from None


def _cmd_host_steps(args) -> int:
    from .detection.hoststep import host_step_study, table
    from .fmi.builds import DIST

    steps = [float(x) for x in args.steps.split(",")]
    out = Path(args.out or DIST / "host_steps.json")
    rows = host_step_study(steps, range(1, args.seeds + 1), range(1, args.motion_seeds + 1), args.budget,
                           args.hours, args.build, out)
    print(table(rows))
    print(f"written: {out}")
    return 0


def _calibrate_budget(args, nominal) -> int:
    from .detection.budget import calibrate_budget
    from .fmi.builds import DIST
    from .detection.calibration import write_ssv

    if (args.trace or args.spec) and args.host_step:
        from .bench.scenarios import ScenarioError
        raise ScenarioError("--budget --trace calibrates at the trace's own sample rate: drop --host-step")
    if args.trace or args.spec:
        from .detection.budget import calibrate_budget_trace
        from .traces.reader import read_trace

        nominal.update(_gains(args))
        tr = read_trace(_trace_spec(args))
        bc = calibrate_budget_trace(tr["current_ref"], tr["position"], args.budget, axis=args.axis,
                                    estimator=nominal, order=args.order, deadband=args.deadband,
                                    fraction=args.fraction)
    else:
        bc = calibrate_budget(args.axis, args.budget, fit_hours=args.hours, check_hours=2 * args.hours,
                              order=args.order, deadband=args.deadband, estimator=nominal, progress=True,
                              host_step=args.host_step)
        from .detection.hoststep import GLR_MAX_HOST_STEP
        if args.host_step and args.host_step > GLR_MAX_HOST_STEP + 1e-12:
            bc.primary = "paper"  # detector 1 does not hold its budget there (dobguard host-steps)
            print(f"  at a host step of {args.host_step * 1e3:g} ms detector 1 does not hold its budget (measured "
                  f"by dobguard host-steps; it does up to {GLR_MAX_HOST_STEP * 1e3:g} ms): the start values "
                  f"written are the paper's rule at the budget (detector 1's under 'glr_parameters')")
    out = Path(args.out or DIST / f"budget_{args.axis}.json")
    bc.save(out)
    write_ssv(bc, out.with_suffix(".ssv"))
    source = f"trace {args.trace or args.spec}" if (args.trace or args.spec) else "simulated idle cruise"
    print(f"budget calibration of the {args.axis} axis from {source}: {args.budget:g} false alarms per hour "
          f"of idle feeding")
    print(f"  whitening AR({bc.order}): mean {bc.glr_mean:.2f} N, innovation sigma {bc.glr_sigma:.3f} N; residual "
          f"autocorrelation lags 1-10 at most {max(abs(r) for r in bc.whiteness):.4f} (independent idle data)")
    print(f"  tail fit lambda(u) = exp({bc.tail.c0:.3f} + {bc.tail.c1:.3f} ln u - u^2/2) per hour from "
          f"{bc.tail.hours:.2f} idle hours; glr_threshold = {bc.glr_threshold:.3f} sigma")
    for row in bc.check:
        print(f"    check at {row['level']:g} sigma over {row['hours']:.2f} h: counted {row['counted']}, "
              f"predicted {row['predicted']:.1f} (predicted/counted {row['ratio']:.2f})")
    pr = bc.paper_rule
    print(f"  the paper's rule at this budget: k = {pr['k']:.3f} (mu +- k sigma: {pr['threshold']:.1f} / "
          f"{pr['threshold_lower']:.1f} N, {pr['consecutive']} samples); at k = 5 it predicts "
          f"{pr['predicted_per_hour_at_5']:.3g} per hour")
    if "learning_std" in pr:
        print(f"  with the adaptation its thresholds follow F_col's tracked sigma: force_collision_sigma = "
              f"{pr['learning_std']:.3f} N (the std {pr['std']:.3f} N on all samples)")
    print(f"  written: {out} and {out.with_suffix('.ssv')} (start values of "
          f"{'detector 1' if bc.primary == 'glr' else 'the paper rule at the budget'}; the paper rule's at "
          f"the budget under 'paper_rule_parameters', detector 1's under 'glr_parameters')")
    return 0


def _cmd_run(args) -> int:
    from dataclasses import replace

    import numpy as np

    from .detection.calibration import load_parameters
    from .bench.master import Bench, write_csv
    from .bench.scenarios import get_scenario

    calibration = load_parameters(args.calibration) if args.calibration else None
    if args.ssp:
        from .bench.ssp import run_ssp
        result = run_ssp(args.ssp, args.scenario, args.duration)
    else:
        from .fmi.builds import DIST
        from .build import ensure_built
        sc = get_scenario(args.scenario)
        ensure_built(DIST, args.build)
        if args.seed is not None:
            sc = sc.with_seed(args.seed)
        if args.stop:
            sc = replace(sc, stop_reaction=True)
        if args.duration is not None:  # 0 too: the scenario refuses it, naming the duration
            sc = replace(sc, duration=args.duration)
        if args.estimator_step is not None:
            sc = replace(sc, estimator_step=args.estimator_step)
            sc.estimator_every()  # a bad step is refused before any build
        with Bench(build=args.build) as bench:
            if args.out:  # streamed: memory stays bounded for any duration
                s = bench.run(sc, calibration, progress=args.progress, out=args.out)
                print(f"{args.scenario} ({bench.build} build): {s.rows - 1} steps to t = {s.end_time:.4f} s")
                if s.first_contact_time is not None:
                    print(f"  first contact at {s.first_contact_time:.6f} s, peak true force "
                          f"{s.peak_force_collision_true:.1f} N")
                if s.detection_time is not None:
                    lat = (f", {1e3 * (s.detection_time - s.first_contact_time):.3f} ms after contact"
                           if s.first_contact_time is not None else "")
                    print(f"  collision detected at {s.detection_time:.6f} s{lat}")
                else:
                    print("  no collision detected")
                print(f"  written: {s.path}")
                return 0
            result = bench.run(sc, calibration, progress=args.progress)
    alarm = np.flatnonzero(result["estimator.collision"])
    contact = np.flatnonzero(result["plant.contact"])
    print(f"{args.scenario}: {len(result) - 1} steps to t = {result['time'][-1]:.4f} s")
    if contact.size:
        print(f"  first contact at {result['time'][contact[0]]:.6f} s, peak true force "
              f"{np.abs(result['plant.force_collision_true']).max():.1f} N")
    if alarm.size:
        t_det = result["estimator.detection_time"][alarm[0]]
        lat = f", {1e3 * (t_det - result['time'][contact[0]]):.3f} ms after contact" if contact.size else ""
        print(f"  collision detected at {t_det:.6f} s{lat}")
    else:
        print("  no collision detected")
    if args.csv:
        print(f"  written: {write_csv(result, args.csv)}")
    return 0


def _trace_spec(args):
    from .traces.reader import TraceSpec

    opts = {k: getattr(args, k) for k in ("time_column", "time_unit", "sample_rate", "current_column",
                                          "current_unit", "rated_current", "position_column", "position_unit",
                                          "counts_per_rev", "lead", "delimiter", "decimal", "comment")
            if getattr(args, k) is not None}
    if opts.get("current_unit") == "Nm" and args.torque_constant is not None:
        opts["torque_constant"] = args.torque_constant  # the trace's torque to current, and the estimator's Kt
    if opts.get("delimiter") in ("tab", "\\t"):
        opts["delimiter"] = "\t"
    if args.no_time_column:
        opts["time_column"] = None
    if args.spec:
        return TraceSpec.from_toml(args.spec, **({"path": args.trace} if args.trace else {}), **opts)
    if not args.trace:
        raise ValueError("give a TRACE file or --spec FILE.toml")
    return TraceSpec(path=args.trace, **opts)


def _cmd_replay(args) -> int:
    from .detection.calibration import load_parameters
    from .traces.replay import replay

    spec = _trace_spec(args)
    params = load_parameters(args.parameters) if args.parameters else {}
    params.update(_gains(args))
    from .fmi.builds import DIST
    # Default results go under the working folder's dist/, never beside a shipped example.
    out = args.out or DIST / (spec.path.stem + ("_replay.parquet" if _has_pyarrow() else "_replay.csv"))
    res = replay(spec, out, params, preset=args.preset, use_fmu=args.fmu)
    print(f"{spec.path}: {res.rows} samples, {res.duration:.3f} s, {'FMU' if args.fmu else 'core'} path; "
          f"threshold {res.parameters['threshold']:.1f} N / {res.parameters['threshold_lower']:.1f} N, "
          f"{res.parameters['consecutive']} samples")
    for d in res.detections:
        print(f"  detection at t = {d.time:.6f} s (row {d.row}), peak |F_col^| {d.peak_force:.1f} N")
    if not res.detections:
        print("  no detection")
    print(f"  written: {res.output}")
    if args.plot:
        from .traces.replay import plot_replay
        print(f"  plot: {plot_replay(res.output, res, args.plot)}")
    return 0


def _gains(args) -> dict:
    """--torque-constant and --lead: how the estimator turns the trace's current into force."""
    return {k: v for k, v in (("torque_constant", args.torque_constant), ("lead", args.lead)) if v is not None}


def _has_pyarrow() -> bool:
    try:
        import pyarrow  # noqa: F401
        return True
    except ImportError:
        return False


def _cmd_identify(args) -> int:
    from .traces.replay import identify

    spec = _trace_spec(args)
    idn = identify(spec, preset=args.preset, mass_stage=args.mass_stage, min_speed=args.min_speed,
                   torque_constant=args.torque_constant, lead=args.lead)
    print(f"identification from {spec.path}: {idn.samples_used} of {idn.samples} samples moving faster than "
          f"{args.min_speed} m/s")
    for name, unit in (("mass_total", "kg"), ("damping", "N/(m/s)"), ("coulomb", "N"), ("force_gravity", "N")):
        ci = idn.ci95.get(name)
        print(f"  {name:14s} {getattr(idn, name):10.4g} {unit:8s}" + (f" +- {ci:.3g} (95 %)" if ci is not None else
                                                                     " (not identified)"))
    print(f"  residual (the estimate of F_col) std {idn.residual_std:.1f} N, lag-1 correlation "
          f"{idn.residual_lag1:.3f}; velocity/sign correlation {idn.velocity_sign_correlation:.3f}")
    for w in idn.warnings:
        print(f"  warning: {w}")
    from .fmi.builds import DIST
    out = Path(args.out or DIST / (spec.path.stem + "_identified.json"))
    replaced = out.exists()
    idn.save(out)
    print(f"  written: {out} (estimator start values: {', '.join(idn.parameters())})"
          + ("; it replaced the previous result there" if replaced else ""))
    return 0


def _cmd_report(args) -> int:
    from .replication.paper import default_out

    if args.dir is None:
        args.dir = default_out()
    if Path(args.dir).is_file():  # a study's results file
        from .studies.report import study_report
        paths = study_report(args.dir, args.figures)
    else:
        from .replication.paper import load, table
        from .replication.report import figures

        if (Path(args.dir) / "replication.json").exists():
            # the table again, and as Markdown beside the results
            text = table(load(args.dir)[0])
            print(text)
            md = Path(args.dir) / "replication.md"
            md.write_text(text + "\n")
            print(f"\ntable: {md}")
        paths = figures(args.dir, args.figures)
        print("figures:")
    for p in paths:
        print(p)
    return 0


def _cmd_machine_study(args) -> int:
    from .fmi.builds import DIST
    from .studies.machine import MachineStudy, _columns, machine_report, read_machine_results, run_machine_study
    from .studies.runner import check_results_file

    study = MachineStudy.from_toml(args.spec)
    if args.build:
        from dataclasses import replace
        study = replace(study, build=args.build)
    out = Path(args.out) if args.out else DIST / "studies" / f"{study.name}.csv"
    points = study.points()
    done = check_results_file(out, study.tag, _columns())  # another study's file: refused before any run
    print(f"machine study {study.name}: {len(points)} points -> {out}" + (f" ({done} already there)" if done else ""))
    run_machine_study(study, out, scheduler=args.scheduler, workers=args.workers,
                      serial=True if args.serial else None)
    rows = read_machine_results(out)
    failed = [r for r in rows if r.get("error")]
    files = machine_report(out)
    print(files["summary"].read_text(), end="")
    print(f"{len(rows)} points in {out}; {len(failed)} failed" + (f" (first: {failed[0]['error']})" if failed else ""))
    print("report: " + ", ".join(str(p) for p in files.values()))
    return 1 if failed else 0


def _cmd_study(args) -> int:
    from .studies.machine import is_machine_study
    from .studies.runner import StudySpec, _columns, check_results_file, choose_serial, read_results, run_study

    if is_machine_study(args.spec):
        return _cmd_machine_study(args)
    spec = StudySpec.from_toml(args.spec)
    from .fmi.builds import DIST
    out = Path(args.out or DIST / "studies" / f"{spec.name}.csv")
    points = spec.points()
    total = len(points)
    done = check_results_file(out, spec.tag, _columns(spec))  # another study's file: refused before any run
    if done == total:
        print(f"study {spec.name}: already complete, all {total} points in {out} (nothing to run)")
    elif done:
        print(f"study {spec.name}: resuming, {done} of {total} points already in {out}")
    else:
        print(f"study {spec.name}: {total} points -> {out}")
    if args.build:
        from dataclasses import replace
        spec = replace(spec, build=args.build)
    serial = True if args.serial else None
    if serial is None and args.scheduler is None and args.workers is None and done < total:
        from .studies.runner import finished_ids

        ids = finished_ids(out)
        serial, seconds = choose_serial([p for p in points if p["id"] not in ids], spec.duration)
        print(f"  about {seconds:.0f} s of work: " + ("in this process (Dask's start would cost more than it saves; "
                                                      "--workers N runs it on Dask)" if serial else
                                                      "on Dask's local cluster (--serial: in this process)"))
    run_study(spec, out, scheduler=args.scheduler, workers=args.workers, serial=serial)
    rows = read_results(out)
    failed = [r for r in rows if r.get("error")]
    print(f"{len(rows)} points in {out}; {len(failed)} failed" + (f" (first: {failed[0]['error']})" if failed else ""))
    print(f"report: dobguard report {out}")
    return 1 if failed else 0  # a failed point fails the command (a CI job must notice)


#: The commands whose --out is a results folder (the others': a file).
FOLDER_OUT = ("replicate", "verify-budget", "robustness", "crashes")


def _check_writable(path: Path, folder_out: bool = False) -> None:
    """ValueError naming ``path`` where a file (``folder_out``: a results folder) cannot be written there
    (checked without creating anything: the nearest existing folder at or above it must be a writable
    folder)."""
    import os

    if path.is_dir() and not folder_out:
        raise ValueError(f"{path} is a folder: give a file name for --out")
    if path.exists() and folder_out and not path.is_dir():
        raise ValueError(f"{path} is a file: give a folder for --out")
    folder = path if folder_out and path.is_dir() else path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise ValueError(f"{path}: cannot be written ({folder} is a file, not a folder)")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ValueError(f"{path}: cannot be written (no write permission in {folder})")


def _length(text: str) -> float:
    """A length: metres, or with a unit (-5mm, -0.2in)."""
    from .machine.setup import parse_length

    try:
        return parse_length(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _positive_int(text: str) -> int:
    """A whole number >= 1 (a count of workers)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is not >= 1")
    return value


def _seed(text: str) -> int:
    """A plant noise seed: what the FMU's Integer variable holds, without a sign to ignore."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if not 0 <= value <= 2**31 - 1:
        raise argparse.ArgumentTypeError(f"{value} is outside 0 to 2147483647 (the plant's seed is an FMI "
                                         f"Integer: a larger one would wrap, a negative one alias another)")
    return value


def shipped(path: Path) -> Path:
    """``path`` as given where it exists, else a ``dobguard/...`` path inside the installed package.

    The README's examples name the files that ship with dobguard by their place in the
    source tree (``dobguard/data/example_trace_x.toml``); from any other folder, or with
    the package installed from a wheel, they resolve to the package's own copy.
    """
    path = Path(path)
    if path.exists() or not path.parts or path.parts[0] != "dobguard" or path.is_absolute():
        return path
    candidate = Path(__file__).resolve().parent.joinpath(*path.parts[1:])
    return candidate if candidate.exists() else path


def _add_trace_options(p) -> None:
    """Where the signals are in a trace and in which units (replay, identify, calibrate --trace)."""
    p.add_argument("--spec", type=Path, help="TOML with the trace options below (keys = option names with _)")
    p.add_argument("--time-column", help="time column (default: time)")
    p.add_argument("--no-time-column", action="store_true", help="fixed sample rate, no time column")
    p.add_argument("--time-unit", choices=["s", "ms"], help="unit of the time column (default s)")
    p.add_argument("--sample-rate", type=float, help="[Hz] without a time column")
    p.add_argument("--current-column", help="current reference column (default: current_ref; a bench result's "
                                            "plant.current_ref is found by itself)")
    p.add_argument("--current-unit", choices=["A", "mA", "%", "permille", "Nm"],
                   help="unit of the current (default A; %% and permille of --rated-current; Nm: a torque, "
                        "with --torque-constant)")
    p.add_argument("--rated-current", type=float, help="[A] for --current-unit %% or permille")
    p.add_argument("--position-column", help="encoder position column (default: position; a bench result's "
                                             "plant.position is found by itself)")
    p.add_argument("--position-unit", choices=["m", "mm", "counts", "rad"],
                   help="unit of the position (default m; counts need --counts-per-rev, counts and rad --lead)")
    p.add_argument("--counts-per-rev", type=int, help="encoder counts per screw revolution (e.g. 1048576)")
    p.add_argument("--delimiter", help="CSV cell separator: , ; tab or | (default: the one the header line holds)")
    p.add_argument("--decimal", choices=[".", ","], help="decimal mark of the numbers (default .; , with "
                                                         "--delimiter ; as German-locale exports write)")
    p.add_argument("--comment", help="lines starting with this character are skipped (default #; '' for none)")
    p.add_argument("--lead", type=float, help="[m/rev] screw lead: position conversion and the estimator "
                                              "(default 0.016)")
    p.add_argument("--torque-constant", type=float,
                   help="[N.m/A] the motor's Kt from its data sheet: current to force (default 0.8, assumed)")


def _add_build(p) -> None:
    from .fmi.builds import BUILDS

    p.add_argument("--build", choices=BUILDS, default=None,
                   help="FMU build: native (C, FMI 2.0), fmi3 (C, FMI 3.0) or python (pythonfmu); "
                        "default: native where it is built or a C compiler is found")


def _add_idle_tasks(p) -> None:
    """The options of commands that count idle hours in tasks on Dask (verify-budget, robustness)."""
    p.add_argument("--budget", type=float, default=1e-3,
                   help="false alarms per hour of a calibration made here (default 0.001)")
    p.add_argument("--task-hours", type=float, default=10.0, help="idle hours per task, one seed each (default 10)")
    p.add_argument("--scheduler", default=None, help="a Dask scheduler's address (default: a LocalCluster)")
    p.add_argument("--workers", type=int, default=None, help="LocalCluster worker processes (default: one per CPU)")
    p.add_argument("--serial", action="store_true", help="no Dask: the tasks one after the other here")


def build_parser() -> argparse.ArgumentParser:
    """The ``dobguard`` argument parser: every subcommand and its options."""
    from . import __version__
    from .bench.scenarios import PAPER_SCENARIOS, scenario_names

    parser = argparse.ArgumentParser(
        prog="dobguard", description="Sensorless tool-collision detection for machine-tool feed axes: build the "
        "FMUs, replicate the paper, calibrate, run the bench, replay and identify servo traces, run studies.",
        epilog="Results go under ./dist/ (or $DOBGUARD_DIST) unless --out says otherwise.")
    parser.add_argument("--version", action="version", version=f"dobguard {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    parser._subcommands = sub.choices  # name -> subparser (main() reports a subcommand's bad options there)
    p = sub.add_parser("build", help="build and validate the FMUs, the SSP and the container into dist/")
    p.add_argument("names", nargs="*", default=[],
                   help="FMUs to build: CollisionEstimator, BallScrewAxis (default: all builds, the SSP and container)")
    p.add_argument("--dest", default=None, help="output folder (default: ./dist)")
    p.add_argument("--platforms", default=None,
                   help="binaries in the native FMUs: 'all' or a comma list of linux64, win64, aarch64-linux, "
                        "darwin64, aarch64-darwin (default: this machine's; cross compilers: docs/native.md)")
    p.add_argument("--prebuilt", action="store_true",
                   help="write the native FMUs into the package (a wheel built after it ships them), nothing else")
    p.set_defaults(func=_cmd_build)
    p = sub.add_parser("replicate", help="the main job: the paper replication (build if needed, calibrate, "
                                         "collision tests, table, figures)")
    _add_build(p)
    p.add_argument("--seeds", type=int, default=10, help="noise seeds per collision test (default 10)")
    p.add_argument("--out", type=Path, default=None,
                   help="results folder: table, calibrations, traces, figures (default: ./dist/replication)")
    p.add_argument("--figures", type=Path, default=None, help="also write the figures here")
    p.add_argument("--no-detectors", action="store_true",
                   help="skip the detector comparison at a false-alarm budget (written to OUT/detectors)")
    p.add_argument("--detector-seeds", type=int, default=20,
                   help="noise seeds per collision test of the detector comparison (default 20)")
    p.add_argument("--budget", type=float, default=1e-3,
                   help="false alarms per hour of the comparison (default 0.001: one per 1000 h)")
    p.add_argument("--budget-hours", type=float, default=1.0,
                   help="idle hours of the budget's tail fit, twice that for its check (default 1)")
    p.set_defaults(func=_cmd_replicate)
    p = sub.add_parser("verify-budget", help="count both detectors' false alarms over many idle hours on seeds the "
                                             "calibration never used (Dask; resumable)")
    p.add_argument("--hours", type=float, default=3000.0, help="idle hours per axis (default 3000)")
    p.add_argument("--axis", choices=["x", "z", "both"], default="both", help="axis preset (default both)")
    p.add_argument("--calibrations", type=Path, default=None,
                   help="folder with budget_<axis>.json (calibrate --budget, or replicate's OUT/detectors); "
                        "default: calibrate here first")
    _add_idle_tasks(p)
    p.add_argument("--out", type=Path, default=None,
                   help="results folder (default ./dist/verify_budget): tasks, summary, a calibration made here")
    p.set_defaults(func=_cmd_verify_budget)
    p = sub.add_parser("robustness", help="the false-alarm budget with the plant changed from the calibration "
                                          "(friction, noise, mass), both detectors with and without adaptation")
    _add_build(p)
    p.add_argument("--hours", type=float, default=300.0,
                   help="idle hours per mismatch with the adaptation (default 300)")
    p.add_argument("--hours-fixed", type=float, default=2.0,
                   help="idle hours per mismatch with the fixed nominal model (default 2)")
    p.add_argument("--axis", choices=["x", "z", "both"], default="both", help="axis preset (default both)")
    p.add_argument("--mismatch", default=None,
                   help="rows, comma-separated (default all: nominal, viscous +30 %%, noise +20 %%, Coulomb +30 %%, "
                        "mass -10 %%, mass +10 %%)")
    p.add_argument("--no-motion", action="store_true",
                   help="idle hours only (no strokes, reversals, drills and drift on the bench)")
    p.add_argument("--drift-minutes", type=float, default=10.0,
                   help="the drift scenario's ramp of the viscous friction, +30 %% over this long (0: none)")
    p.add_argument("--calibrations", type=Path, default=None,
                   help="folder with budget_<axis>.json and budget_adapt_<axis>.json (calibrate --budget, and with "
                        "--adapt) of the nominal plant; default: calibrate here first")
    _add_idle_tasks(p)
    p.add_argument("--out", type=Path, default=None,
                   help="results folder (default ./dist/robustness): tasks, tables, a calibration made here")
    p.set_defaults(func=_cmd_robustness)
    p = sub.add_parser("calibrate", help="thresholds from an idle run (simulated, or a trace CSV)")
    _add_build(p)
    p.add_argument("--axis", choices=["x", "z"], default="x", help="axis preset (default x)")
    p.add_argument("--seeds", default=None, help="idle-run seeds, comma-separated (simulated idle; default 1,2,3,4, "
                                               "more with the DOB at a host rate above 1 ms: as many samples)")
    p.add_argument("--trace", type=Path, help="idle trace, CSV or Parquet: a servo trace, or a bench result of "
                                              "dobguard run --out (instead of simulated idle runs)")
    _add_trace_options(p)
    p.add_argument("--fraction", type=float, default=0.98, help="keep samples above this fraction of top speed")
    p.add_argument("--parameters", type=Path, help="JSON from identify: the nominal model to calibrate with")
    p.add_argument("--k", type=float, default=5.0, help="thresholds at mu +- k sigma (default 5, the paper's)")
    p.add_argument("--consecutive", type=int, default=3, help="successive samples beyond a threshold (default 3)")
    p.add_argument("--budget", type=float, nargs="?", const=1e-3, default=None,
                   help="calibrate detector 1 (whitened GLR bank) to this many false alarms per hour of idle "
                        "feeding (default when given without a value: 0.001, one per 1000 h)")
    p.add_argument("--hours", type=float, default=1.0,
                   help="with --budget: idle hours of the tail fit, twice that for the check (default 1)")
    p.add_argument("--order", type=int, default=12, help="with --budget: AR order of the whitening, 1-16 (default 12)")
    p.add_argument("--host-step", type=float, metavar="H", default=None,
                   help="[s] calibrate for an estimator a host steps every H (a multiple of 0.125 ms, e.g. 0.001): "
                        "idle runs stepped the same way; the file says the step (calibration_step)")
    p.add_argument("--host-mode", choices=["foh", "rate"], default=None,
                   help="with --host-step: 'foh' keeps the 8 kHz filters and interpolates the host's inputs, "
                        "'rate' runs the DOB at the host's rate (sample_time = H, cutoff <= 0.9/H; written "
                        "with the thresholds). Default: foh for the paper's rule up to 1 ms, else rate")
    p.add_argument("--deadband", type=float, default=0.02,
                   help="with --budget: velocity_deadband of the Coulomb term [m/s] (default 0.02)")
    p.add_argument("--adapt", action="store_true",
                   help="calibrate the adaptive detector (adapt = 1, the nominal model following the machine; "
                        "docs/detectors.md): the idle runs with it, adapt = 1 in the written start values")
    p.add_argument("--out", type=Path, default=None,
                   help="calibration JSON (default ./dist/calibration_AXIS.json, with --budget "
                        "./dist/budget_AXIS.json; an .ssv is written beside it)")
    p.set_defaults(func=_cmd_calibrate)
    p = sub.add_parser("host-steps", help="the estimator stepped by a host at 0.125-2 ms, calibrated at each step: "
                                          "idle sigma, threshold, detections, latency, false alarms")
    _add_build(p)
    p.add_argument("--steps", default="0.000125,0.00025,0.0005,0.001,0.002", help="host steps [s], comma-separated")
    p.add_argument("--seeds", type=int, default=20, help="noise seeds per collision test (default 20)")
    p.add_argument("--motion-seeds", type=int, default=10, help="seeds per move without collision (default 10)")
    p.add_argument("--budget", type=float, default=1e-3, help="false alarms per idle hour (default 0.001)")
    p.add_argument("--hours", type=float, default=0.25, help="idle hours of each tail fit (check: twice)")
    p.add_argument("--out", type=Path, help="JSON of the rows (default ./dist/host_steps.json)")
    p.set_defaults(func=_cmd_host_steps)
    p = sub.add_parser("run", help="run one scenario on the bench (or an SSP) and write CSV")
    _add_build(p)
    p.add_argument("scenario", help=f"a scenario name ({scenario_names()})")
    p.add_argument("--seed", type=_seed, help="noise seed of the plant, 0 to 2147483647 (an FMI Integer; "
                                              "default: the scenario's)")
    p.add_argument("--stop", action="store_true", help="wire the alarm to the plant's stop input")
    p.add_argument("--duration", type=float, help="[s] run length, a multiple of 0.125 ms (default: the scenario's)")
    p.add_argument("--calibration", type=Path, help="calibration JSON: estimator start values")
    p.add_argument("--estimator-step", type=float, metavar="H",
                   help="[s] step the estimator every H, a multiple of 0.125 ms, as a slower host does "
                        "(e.g. 0.001; default: every sample); calibrate for it with calibrate --host-step H")
    p.add_argument("--ssp", type=Path, help="run this SSP's bench (its parameter set named SCENARIO)")
    where = p.add_mutually_exclusive_group()  # one option for one file
    where.add_argument("--csv", type=Path, help="write the result rows as CSV (kept in memory: short runs)")
    where.add_argument("--out", type=Path, help="stream the rows to this .csv or .parquet (bounded memory, any "
                                                "duration; written as .NAME.part until the run ends)")
    p.add_argument("--progress", action="store_true", help="show a progress bar")
    p.set_defaults(func=_cmd_run)
    for name, helptext in (("replay", "run a logged servo trace through the estimator"),
                           ("identify", "least-squares fit of the nominal model (Man, Dan, Can, gravity) from a trace")):
        p = sub.add_parser(name, help=helptext)
        p.add_argument("trace", nargs="?", type=Path, help="CSV or Parquet trace (or a bench result of dobguard run)")
        _add_trace_options(p)
        p.add_argument("--preset", choices=["x", "z"], default="x", help="nominal axis model / filter settings")
        p.add_argument("--out", type=Path, help="result file (default ./dist/TRACE_replay.parquet, .csv without "
                                                "pyarrow)" if name == "replay" else
                       "result file (default ./dist/TRACE_identified.json; an existing one is replaced, and said)")
        if name == "replay":
            p.add_argument("--parameters", type=Path, help="JSON from calibrate or identify: estimator start values")
            p.add_argument("--fmu", action="store_true", help="run CollisionEstimator.fmu instead of the core")
            p.add_argument("--plot", type=Path, help="PNG of the trace with threshold and detections")
            p.set_defaults(func=_cmd_replay)
        else:
            p.add_argument("--mass-stage", type=float, help="[kg] to turn the constant force into gravity")
            p.add_argument("--min-speed", type=float, default=0.005, help="[m/s] slower samples are left out")
            p.set_defaults(func=_cmd_identify)
    p = sub.add_parser("study", help="run (or resume) a what-if study from a TOML file: on Dask where it is large "
                                     "enough to gain from it, else in this process")
    _add_build(p)
    p.add_argument("spec", type=Path, help="study TOML ([study] and [axes]; examples in dobguard/data/studies/)")
    p.add_argument("--out", type=Path, help="results CSV (default ./dist/studies/NAME.csv); existing points are skipped")
    p.add_argument("--scheduler", help="address of an existing Dask scheduler (runs there; default: a LocalCluster "
                                       "where the study is large enough)")
    p.add_argument("--workers", type=_positive_int, help="worker processes of the local cluster (default: the cores); "
                                                        "giving it runs the study on Dask")
    p.add_argument("--serial", action="store_true", help="run in this process, no Dask (the same rows)")
    p.set_defaults(func=_cmd_study)
    p = sub.add_parser("report", help="plot a replication folder, or a study's results CSV with its report")
    p.add_argument("dir", nargs="?", type=Path, default=None,
                   help="a replication folder (default ./dist/replication) or a study's results CSV")
    p.add_argument("--figures", type=Path, default=None, help="where the figures go (default: beside the results)")
    p.set_defaults(func=_cmd_report)
    p = sub.add_parser("plan", help="a part program (G-code) planned into the NC's path table (NcProgram.fmu)")
    p.add_argument("program", type=Path, help="the part program, e.g. dobguard/data/machine/pocket_drill.nc")
    p.add_argument("--out", type=Path, default=None, help="the path table (default: PROGRAM.path here)")
    p.add_argument("--tool-offset-error", type=_length, default=0.0,
                   help="the tool length offset entered this far off: metres, or with a unit (-0.005, =-5mm, =-0.2in; "
                        "negative: too short, the tool goes deeper)")
    p.add_argument("--tool", type=int, default=0,
                   help="the offset number H the error is in (default 0: the tool that cuts first)")
    p.add_argument("--feed-override", type=float, default=1.0, help="factor on every programmed feed (default 1)")
    p.add_argument("--show", action="store_true", help="print the table readable")
    p.set_defaults(func=_cmd_plan)
    p = sub.add_parser("machine", help="a part program on the three-axis machine: NC, three axes with an estimator "
                                       "each, the workspace, one stop")
    p.add_argument("program", type=Path, help="the part program, e.g. dobguard/data/machine/crash_z_minus.nc")
    p.add_argument("--tool-offset-error", type=_length, default=0.0,
                   help="the tool length offset entered this far off: metres, or with a unit (-0.005, =-5mm, =-0.2in; "
                        "negative: too short, the tool goes deeper)")
    p.add_argument("--tool", type=int, default=0,
                   help="the offset number H the error is in (default 0: the tool that cuts first)")
    p.add_argument("--feed-override", type=float, default=1.0, help="factor on every programmed feed (default 1)")
    p.add_argument("--rapid-line", type=int, default=0,
                   help="a program line whose G1 runs as a rapid G0 (a wrong program line; the crash is scored from it)")
    p.add_argument("--stop", action="store_true", help="the estimators' alarm (OR) stops every drive")
    p.add_argument("--seed", type=_seed, default=1, help="noise seed of axis x (y, z: +1000, +2000)")
    p.add_argument("--duration", type=float, default=None, help="simulated time [s] (default: the program's + 0.2 s)")
    p.add_argument("--build", choices=["native", "fmi3", "python"], default=None,
                   help="which FMUs (default native where a C compiler is)")
    p.add_argument("--out", type=Path, default=None, help="the rows to a .csv or .parquet file")
    p.add_argument("--progress", action="store_true", help="a progress bar")
    _monitor_options(p)
    p.set_defaults(func=_cmd_machine)
    p = sub.add_parser("machine-ssp", help="the machine's SSP (dist/Machine.ssp, for OMSimulator and FMPy): write it, "
                                           "run a parameter set, compare another tool's result with it")
    p.add_argument("--ssp", type=Path, default=None, help="the package (default dist/Machine.ssp, written if stale)")
    p.add_argument("--write", type=Path, default=None, metavar="FILE",
                   help="write a package to FILE (binding --bind's set), and use it")
    p.add_argument("--bind", default="crash_z_minus", metavar="SET",
                   help="with --write: the set the system binds, and its duration the default experiment's "
                        "(default crash_z_minus)")
    p.add_argument("--build", choices=["native", "python"], default=None,
                   help="with --write: which FMI 2.0 FMUs it packs (default native where a C compiler is)")
    p.add_argument("--run", default=None, metavar="SET",
                   help="run this parameter set (crash_z_minus, crash_z_minus_nostop, pocket_drill, ...) through FMPy")
    p.add_argument("--compare", type=Path, default=None, metavar="RESULT",
                   help="another tool's result file of the same set (.mat or .csv, e.g. OMSimulator's): every "
                        "machine column against the FMPy run's (exit 1 where any differs)")
    p.add_argument("--out", type=Path, default=None, help="the FMPy run's rows to a .csv or .parquet file")
    p.set_defaults(func=_cmd_machine_ssp)
    p = sub.add_parser("crashes", help="the machine's crash scenarios and the tool-offset sweep, with and without "
                                       "the stop: detection, latency, peak force, tool broken, travel")
    p.add_argument("--seeds", type=int, default=10, help="seeds per crash scenario and stop setting (default 10)")
    p.add_argument("--sweep-seeds", type=int, default=1, help="seeds per offset error (default 1)")
    p.add_argument("--build", choices=["native", "fmi3", "python"], default=None,
                   help="which FMUs (default native where a C compiler is)")
    p.add_argument("--out", type=Path, default=None, help="folder (default dist/machine)")
    _monitor_options(p)
    p.set_defaults(func=_cmd_crashes)
    p = sub.add_parser("docs", help="print a component's variable table (Markdown)")
    p.add_argument("component", nargs="?", choices=["estimator", "plant", "nc", "workspace"], default="estimator",
                   help="whose table (default estimator)")
    p.set_defaults(func=_cmd_docs)
    p = sub.add_parser("demo", help="the estimator FMU alone on synthetic signals")
    p.add_argument("--seed", type=_seed, default=1, help="noise seed of the synthetic signals, 0 to 2147483647 "
                                                       "(default 1)")
    p.add_argument("--peak-force", type=float, default=1500.0, help="[N] peak of the 3 ms half-sine impact")
    p.set_defaults(func=_cmd_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``dobguard`` console script."""
    from .bench.scenarios import ScenarioError

    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # an unknown option of a subcommand: its own usage and options, not the top level's
        parser._subcommands[args.command].error(f"unrecognized arguments: {' '.join(extra)}")
    for name in ("spec", "trace"):  # the README's dobguard/data/... examples work from any folder
        if getattr(args, name, None) is not None:
            setattr(args, name, shipped(getattr(args, name)))
    try:
        if getattr(args, "out", None) is not None:
            _check_writable(Path(args.out), args.command in FOLDER_OUT)  # before the work, not after it
        return args.func(args)
    except (ScenarioError, FileNotFoundError, ValueError) as exc:  # TraceError, StudyError are ValueErrors
        print(f"dobguard {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C: a line, not a traceback; nothing half-written under the name asked for
        out = getattr(args, "out", None)
        part = Path(out).with_name(f".{Path(out).name}.part") if out else None
        kept = f"; the rows so far are in {part}" if part is not None and part.exists() else ""
        if args.command == "study":  # its rows are whole points, appended as each ends
            kept = "; the points finished so far are in its results file: the same command resumes"
        print(f"dobguard {args.command}: interrupted{kept}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
