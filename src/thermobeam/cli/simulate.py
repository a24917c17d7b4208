"""``thermobeam simulate``: one scenario's run (ideal, sampled and noisy, as implemented, on
the full blade, or the robust digital controller) into results.nc, summary.json and PNGs."""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from thermobeam._core.validation import count_type, number_type
from thermobeam.errors import ParameterError, SimulationBlowUp
from thermobeam.io.output import RunDirectory, pause_point, prepare_output

if TYPE_CHECKING:
    from thermobeam.robustness.loops import Implementation
    from thermobeam.runs.results import Results
    from thermobeam.runs.scenario import Scenario

from thermobeam.cli._common import (
    SIMULATION_FLAGS,
    add_model_args,
    add_out_args,
    add_scenario_args,
    add_sim_args,
    as_flags,
    digest,
    model_flags,
    save_run,
    scenario_from_args,
    warn_coarse,
)


def _measurement(args, dt_out: float):
    """The sampled, noisy measurement of the flags (the period defaults to the output cadence
    ``dt_out``), or None."""
    if args.sample_period is None and args.noise_std is None:
        return None
    if args.loop != "output-feedback":
        raise ParameterError("--sample-period/--noise-std",
                             "feed the observer: only with --loop output-feedback")
    from thermobeam.design.observer import SampledMeasurement

    with as_flags({"measurement.period": "--sample-period",
                    "measurement.noise_std": "--noise-std"}):
        measurement = SampledMeasurement(
            period=args.sample_period if args.sample_period is not None else dt_out,
            noise_std=tuple(args.noise_std) if args.noise_std else 0.0, seed=args.seed)
    # The sampled propagator steps at the shorter of the two; checked here, before the design.
    short, long = sorted((measurement.period, dt_out))
    ratio = long / short
    if abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise ParameterError("--sample-period", f"and --dt-out = {dt_out:g} must be whole "
                             "multiples of one another", measurement.period)
    return measurement


#: The flags of an implemented loop (thermobeam.robustness.implemented) by their argparse
#: destination, which is the library's key where the library has one.
IMPLEMENTATION_FLAGS = {"control_period": "--control-period", "input_delay": "--input-delay",
                        "measurement_delay": "--measurement-delay", "u_max": "--u-max",
                        "u_max_torque": "--u-max-torque"}


def _implementation(args, scenario: Scenario) -> tuple[Implementation, float | None] | None:
    """``(Implementation, u_max)`` of the implementation flags, or None when none is given
    (the ideal loop); every combination the model does not cover refused, naming the flags."""
    given = [flag for key, flag in IMPLEMENTATION_FLAGS.items()
             if getattr(args, key) is not None]
    if not given:
        return None
    if args.loop not in ("state-feedback", "output-feedback"):
        raise ParameterError(given[0], "implements a designed law: only with --loop "
                             "state-feedback or output-feedback")
    if args.sample_period is not None or args.noise_std is not None:
        name = "--sample-period" if args.sample_period is not None else "--noise-std"
        raise ParameterError(name, "is the sampled, noisy measurement of the ideal loop and "
                             f"does not combine with {given[0]} (--control-period samples "
                             "the measurements at its own clock)")
    if args.measurement_delay is not None and args.loop != "output-feedback":
        raise ParameterError("--measurement-delay", "delays the measurements of the observer: "
                             "only with --loop output-feedback (state feedback uses the true "
                             "state; its delay is --input-delay)")
    delay = next((f for f in ("--input-delay", "--measurement-delay") if f in given), None)
    if delay is not None and args.control_period is not None:
        raise ParameterError(delay, "together with --control-period (a delay together with "
                             "sampling) is not modelled: give one perturbation at a time")
    if args.u_max is not None and args.u_max_torque is not None:
        raise ParameterError("--u-max-torque", "and --u-max are the same limit: give one")
    limit = "--u-max" if args.u_max is not None else "--u-max-torque"
    if limit in given and args.control_period is None:
        raise ParameterError(limit, "limits the held command: needs --control-period")
    u_max = args.u_max
    if args.u_max_torque is not None:
        from thermobeam.robustness.implemented import input_unit_Nm

        unit = input_unit_Nm(scenario)
        if unit is None:
            raise ParameterError("--u-max-torque", "needs the blade's scaling (J*, omega0*): "
                                 "give --u-max in the input unit of the system")
        u_max = args.u_max_torque / unit
    from thermobeam.robustness.implemented import check_implemented, loop_implementation

    names = {k: v for k, v in IMPLEMENTATION_FLAGS.items() if v in given}
    if u_max is not None:
        names["u_max"] = limit
    with as_flags(names):
        impl = loop_implementation(args.loop, control_period=args.control_period,
                                   input_delay=args.input_delay or 0.0,
                                   measurement_delay=args.measurement_delay or 0.0)
        check_implemented(scenario, args.loop, impl, u_max)
    return impl, u_max


def _simulate_implemented(args, run: Callable[[], Results]) -> int:
    """``simulate`` of a loop through thermobeam.robustness.loops.simulate_loop (``run``: the loop
    as
    implemented, or on the full plant, thermobeam.robustness.implemented): the same run directory as
    an
    ideal run, its summary with the implementation (and the model)."""
    from thermobeam.numerics.simulate import MethodSwitchWarning

    pause_point("design")
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", MethodSwitchWarning)
            with as_flags({"method": "--method"} if args.method else {}):
                results = run()
    except SimulationBlowUp as exc:
        if exc.results is not None:  # saved marked incomplete; main() says where
            save_run(exc.results, args.out, not args.no_figures, args.overwrite)
        raise
    finally:
        for w in caught:
            print(f"thermobeam: warning: {w.message}", file=sys.stderr)
    files = save_run(results, args.out, not args.no_figures, args.overwrite)
    print(json.dumps(digest(results.summary), indent=2))
    print("wrote " + ", ".join(str(f) for f in files))
    return 0


def _simulate_full_plant(args, scenario: Scenario) -> int:
    """``simulate --model timoshenko``: the loop on the full plant
    (thermobeam.robustness.implemented
    .simulate_full_plant), ideal or with the implementation flags."""
    from thermobeam.robustness.implemented import simulate_full_plant

    for flag, value in (("--sample-period", args.sample_period),
                        ("--noise-std", args.noise_std)):
        if value is not None:
            raise ParameterError(flag, "is the sampled, noisy measurement of the slender "
                                 "model's run; on the full plant (--model timoshenko) the "
                                 "measurements are sampled with --control-period")
    impl, u_max = _implementation(args, scenario) or (None, None)
    warn_coarse(scenario, (args.loop,))
    return _simulate_implemented(
        args, lambda: simulate_full_plant(scenario, args.loop, impl, u_max=u_max))


def _simulate_digital(args, scenario: Scenario) -> int:
    """``simulate --loop output-feedback`` of a scenario whose output feedback is the robust
    digital controller (thermobeam.digital.run): its clock from --control-period,
    --input-delay, --measurement-delay (the design's defaults otherwise)."""
    from thermobeam.digital.run import digital_settings, run_digital

    for flag, value in (("--sample-period", args.sample_period),
                        ("--noise-std", args.noise_std), ("--u-max", args.u_max),
                        ("--u-max-torque", args.u_max_torque), ("--method", args.method)):
        if value is not None:
            raise ParameterError(flag, "is not an option of the robust digital controller "
                                 '([model] output_feedback = "robust-digital"): it samples '
                                 "with --control-period and steps exactly")
    settings = digital_settings(scenario, period=args.control_period,
                                input_delay=args.input_delay,
                                measurement_delay=args.measurement_delay)
    pause_point("design")
    run = run_digital(scenario, settings, log=None if args.quiet else
                      (lambda line: print(f"thermobeam: design: {line}", file=sys.stderr)))
    with RunDirectory(args.out, overwrite=args.overwrite, key="--out") as out:
        written = run.write(out.path)
        if not args.no_figures:
            from thermobeam.reports.plots import plot_digital_run

            written += plot_digital_run(run, out.path)
    print(json.dumps(run.summary.to_dict(), indent=2))
    print("wrote " + ", ".join(str(out.final(p)) for p in written))
    return 0


def run(args) -> int:
    prepare_output(args.out, args.overwrite)
    scenario = scenario_from_args(args, tuple(SIMULATION_FLAGS))
    with as_flags(model_flags(args)):
        scenario.check_model(args.loop)
    if (scenario.model.kind == "timoshenko" and args.loop == "output-feedback"
            and scenario.model.output_feedback == "robust-digital"):
        return _simulate_digital(args, scenario)
    if scenario.model.kind == "timoshenko":
        return _simulate_full_plant(args, scenario)
    implementation = _implementation(args, scenario)
    if implementation is not None:
        from thermobeam.robustness.implemented import simulate_implemented

        impl, u_max = implementation
        warn_coarse(scenario, (args.loop,))
        return _simulate_implemented(
            args, lambda: simulate_implemented(scenario, args.loop, impl, u_max=u_max))
    measurement = _measurement(args, scenario.simulation.dt_out)
    warn_coarse(scenario, (args.loop,))
    from tqdm import tqdm

    from thermobeam.numerics.simulate import MethodSwitchWarning
    from thermobeam.runs.run import simulate_scenario

    sim = scenario.simulation
    n_steps = round(sim.t_final / sim.dt_out)
    with tqdm(total=n_steps, desc=f"simulate {args.loop}", unit="step",
              disable=args.quiet or n_steps < 200, file=sys.stderr) as bar:
        def progress(k: int, K: int) -> None:
            pause_point("simulate")
            bar.update(k - bar.n)

        pause_point("design")
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", MethodSwitchWarning)
                results = simulate_scenario(scenario, loop=args.loop, progress=progress,
                                            measurement=measurement)
        except SimulationBlowUp as exc:
            if exc.results is not None:  # saved marked incomplete; main() says where
                save_run(exc.results, args.out, not args.no_figures, args.overwrite)
            raise
        finally:
            for w in caught:  # one line each, like every other message of the command line
                print(f"thermobeam: warning: {w.message}", file=sys.stderr)
    files = save_run(results, args.out, not args.no_figures, args.overwrite)
    print(json.dumps(digest(results.summary), indent=2))
    print("wrote " + ", ".join(str(f) for f in files))
    return 0


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``simulate`` subcommand to the command line's subparsers ``sub``."""
    p = sub.add_parser("simulate",
                       help="simulate a scenario and write results.nc, summary.json, PNGs")
    add_scenario_args(p)
    add_sim_args(p)
    p.add_argument("--loop", default="open", choices=["open", "state-feedback", "output-feedback"],
                   help="open loop (U = 0), the state feedback of Sec. III, or the "
                        "observer-based output feedback of Sec. V")
    p.add_argument("--t-final", dest="t_final", type=number_type(positive=True),
                   help="final (dimensionless) time")
    p.add_argument("--dt-out", dest="dt_out", type=number_type(positive=True),
                   help="output cadence")
    p.add_argument("--method", choices=["expm", "radau", "rk4", "ivp"],
                   help="time integrator (default: the scenario's, radau)")
    add_out_args(p)
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--sample-period", dest="sample_period", type=number_type(positive=True),
                   help="output feedback: sample the measurements xi(0), C X, u(0) with this "
                        "period (zero-order hold) instead of measuring continuously")
    p.add_argument("--noise-std", dest="noise_std", type=number_type(nonnegative=True), nargs="+",
                   help="output feedback: Gaussian noise on the samples (one value, or three: "
                        "xi(0), C X, u(0)); the period defaults to --dt-out")
    p.add_argument("--seed", type=count_type(0), default=0, help="seed of the measurement noise")
    p.add_argument("--control-period", dest="control_period", type=number_type(positive=True),
                   metavar="H", help="digital controller: the command held (zero-order hold) "
                   "for H, computed from the state (state feedback) or the measurements "
                   "(output feedback) sampled at the same clock")
    p.add_argument("--input-delay", dest="input_delay", type=number_type(nonnegative=True),
                   metavar="TAU", help="the plant receives the command TAU late")
    p.add_argument("--measurement-delay", dest="measurement_delay",
                   type=number_type(nonnegative=True), metavar="TAU",
                   help="output feedback: the observer receives the measurements TAU late")
    p.add_argument("--u-max", dest="u_max", type=number_type(positive=True), metavar="U",
                   help="actuator limit |U_g| <= U on the held command (needs "
                        "--control-period)")
    p.add_argument("--u-max-torque", dest="u_max_torque", type=number_type(positive=True),
                   metavar="NM", help="the same limit in N m: |J* omega0*^2 U_g| <= NM (the "
                   "blade)")
    add_model_args(p, u1_source=True)
    p.set_defaults(func=run)
    return p
