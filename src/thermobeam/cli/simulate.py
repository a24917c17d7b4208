"""``thermobeam simulate``: the flags turned into a
:class:`~thermobeam.studies.simulation.SimulationRequest` and run by
:func:`~thermobeam.studies.simulation.simulate_run` (ideal, sampled and noisy, as implemented,
on the full blade, or the robust digital controller) into results.nc, summary.json and PNGs."""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from typing import Any

from thermobeam._core.loop import LOOPS
from thermobeam._core.validation import count_type, number_type
from thermobeam.cli._common import (
    SIMULATION_FLAGS,
    add_model_args,
    add_out_args,
    add_scenario_args,
    add_sim_args,
    as_flags,
    digest,
    model_flags,
    scenario_from_args,
    warn_coarse,
)
from thermobeam.errors import ParameterError
from thermobeam.io.output import pause_point, prepare_output

#: How the library's errors name the request's fields: by the command's flags.
FLAGS = {"loop": "--loop", "sample_period": "--sample-period", "noise_std": "--noise-std",
         "seed": "--seed", "control_period": "--control-period", "input_delay": "--input-delay",
         "measurement_delay": "--measurement-delay", "u_max": "--u-max",
         "u_max_torque": "--u-max-torque", "dt_out": "--dt-out", "out": "--out"}


def run(args) -> int:
    prepare_output(args.out, args.overwrite)
    scenario = scenario_from_args(args, tuple(SIMULATION_FLAGS))
    from tqdm import tqdm

    from thermobeam.numerics.simulate import MethodSwitchWarning
    from thermobeam.studies.simulation import (
        Engine,
        SimulationRequest,
        check_request,
        simulate_run,
    )

    request = SimulationRequest(
        loop=args.loop, sample_period=args.sample_period,
        noise_std=tuple(args.noise_std) if args.noise_std else None, seed=args.seed,
        control_period=args.control_period, input_delay=args.input_delay,
        measurement_delay=args.measurement_delay, u_max=args.u_max,
        u_max_torque=args.u_max_torque, figures=not args.no_figures)
    with as_flags(model_flags(args)):
        checked = check_request(scenario, request, names=FLAGS)
    engine = checked.engine
    if engine is Engine.DIGITAL and args.method is not None:
        raise ParameterError("--method", "is not an option of the robust digital controller "
                             '([model] output_feedback = "robust-digital"): it samples with '
                             "--control-period and steps exactly")
    if engine is not Engine.DIGITAL:
        warn_coarse(scenario, (args.loop,))
    sim = scenario.simulation
    n_steps = round(sim.t_final / sim.dt_out)
    with tqdm(total=n_steps, desc=f"simulate {args.loop}", unit="step", file=sys.stderr,
              disable=args.quiet or engine is not Engine.IDEAL or n_steps < 200) as bar:
        def progress(k: int, K: int) -> None:
            pause_point("simulate")
            bar.update(k - bar.n)

        def log(line: str) -> None:
            if not args.quiet:
                print(f"thermobeam: design: {line}", file=sys.stderr)

        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", MethodSwitchWarning)
                with as_flags({"method": "--method"} if args.method else {}):
                    outcome = simulate_run(scenario, checked, args.out,
                                           overwrite=args.overwrite, names=FLAGS,
                                           progress=progress, log=log)
        finally:
            for w in caught:  # one line each, like every other message of the command line
                print(f"thermobeam: warning: {w.message}", file=sys.stderr)
    printed = (outcome.summary.to_dict() if engine is Engine.DIGITAL
               else digest(outcome.summary))
    print(json.dumps(printed, indent=2))
    print("wrote " + ", ".join(str(f) for f in outcome.files))
    return 0


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``simulate`` subcommand to the command line's subparsers ``sub``."""
    p = sub.add_parser("simulate",
                       help="simulate a scenario and write results.nc, summary.json, PNGs")
    add_scenario_args(p)
    add_sim_args(p)
    p.add_argument("--loop", default="open", choices=list(LOOPS),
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
                        "period (zero-order hold) instead of measuring continuously (with "
                        "--control-period: equal to it)")
    p.add_argument("--noise-std", dest="noise_std", type=number_type(nonnegative=True), nargs="+",
                   help="output feedback: Gaussian noise on the samples (one value, or three: "
                        "xi(0), C X, u(0)); the period defaults to --dt-out, or with "
                        "--control-period is that clock")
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
