"""``thermobeam gym-eval``: the baseline policies on the same seeded episodes of an environment.

Writes ``table.md`` (per policy: mean return, final energy ratio, peak input, fraction
stable), ``episodes.csv`` (every episode), ``evaluation.json`` and ``evaluation.png`` (the
first episode's tip displacement and energy for every policy, and the final energies) in
``--out``, and prints the table.  Bad options are one line naming the option (exit 2).

This module imports nothing of Gymnasium, so that the command line registers the command
without it; running it without Gymnasium is an error that names the extra.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from typing import Any

from thermobeam._core.validation import count_type, number_type
from thermobeam.errors import ParameterError
from thermobeam.gym.ids import ENV_IDS
from thermobeam.io.output import atomic_write_text, prepare_output

#: The command's default environment.
DEFAULT_ENV = "thermobeam/RealBlade-v0"
#: Environment options the command sets (flag destination -> option name).
OPTION_FLAGS = {"horizon": "--horizon", "nx": "--nx", "control_period": "--control-period",
                "input_delay": "--input-delay", "measurement_delay": "--measurement-delay",
                "noise_std": "--noise-std", "u_max": "--u-max"}


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``gym-eval`` subcommand to the command line's ``subparsers``.

    Parameters
    ----------
    subparsers
        The ``add_subparsers()`` object of the command line.

    Returns
    -------
    argparse.ArgumentParser
        The subcommand's parser (its handler: :func:`run`).
    """
    p = subparsers.add_parser(
        "gym-eval", help="evaluate the baseline policies on the same seeded episodes of a "
                         "Gymnasium environment of the blade; write a table and a figure "
                         "(needs the extra 'gym')")
    p.add_argument("--env", default=DEFAULT_ENV,
                   help=f"registered environment id (default {DEFAULT_ENV}; see "
                        "docs/gym.md)")
    p.add_argument("--preset", help="scenario preset replacing the id's")
    p.add_argument("--config", help="TOML config file replacing the id's scenario")
    p.add_argument("--episodes", type=count_type(1), default=8, help="episodes (default 8)")
    p.add_argument("--seed", type=count_type(0), default=0,
                   help="seed of the first episode (episode i: seed + i)")
    p.add_argument("--policies", nargs="+", metavar="POLICY",
                   help="zero, state-feedback, output-feedback, lqr, lqg, best (default: "
                        "those that exist for the plant)")
    p.add_argument("--hold", choices=["zero-order", "predictor"],
                   help="slender observer policies: how the observer is fed between samples "
                        "(default predictor)")
    p.add_argument("--linear-policy", dest="linear_policy", metavar="FILE.npz",
                   help="also evaluate a linear policy saved by scripts/gym_ars.py")
    p.add_argument("--horizon", type=number_type(positive=True), help="episode length (time)")
    p.add_argument("--nx", type=count_type(8), help="grid intervals")
    p.add_argument("--control-period", dest="control_period", type=number_type(positive=True),
                   help="the environment's step h")
    p.add_argument("--input-delay", dest="input_delay", type=number_type(nonnegative=True))
    p.add_argument("--measurement-delay", dest="measurement_delay",
                   type=number_type(nonnegative=True))
    p.add_argument("--noise-std", dest="noise_std", type=number_type(nonnegative=True),
                   nargs="+", help="measurement noise (one value or one per measurement)")
    p.add_argument("--u-max", dest="u_max", type=number_type(positive=True), nargs="+",
                   help="input limits (one value or one per input)")
    p.add_argument("--out", required=True, help="output directory (absent or empty)")
    p.add_argument("--overwrite", action="store_true", help="replace a non-empty --out")
    p.set_defaults(func=run)
    return p


def _options(args: argparse.Namespace) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for dest in OPTION_FLAGS:
        v = getattr(args, dest, None)
        if v is not None:
            out[dest] = v[0] if isinstance(v, list) and len(v) == 1 else v
    if args.preset and args.config:
        raise ParameterError("--config", "give --preset or --config, not both")
    if args.preset or args.config:
        out["scenario"] = args.config or args.preset
    return out


def run(args: argparse.Namespace) -> int:
    """Run ``thermobeam gym-eval`` (module docstring); the exit status.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of :func:`add_parser`.

    Returns
    -------
    int
        0 on success.
    """

    target = prepare_output(args.out, args.overwrite)
    try:
        from thermobeam.gym.evaluate import evaluate
        from thermobeam.gym.policies import LinearPolicy, PolicyKind, make_policy
        from thermobeam.gym.registration import make_model
    except ModuleNotFoundError as exc:
        if exc.name != "gymnasium":
            raise
        raise ParameterError("gym-eval", "needs the optional dependency gymnasium: pip "
                             "install 'thermobeam[gym]'") from None
    if args.env not in ENV_IDS:
        raise ParameterError("--env", f"must be one of {', '.join(ENV_IDS)}", args.env)
    valid = [k.value for k in PolicyKind]
    for name in args.policies or ():
        if name not in valid:
            raise ParameterError("--policies", f"must be among {valid}", name)
    options = _options(args)
    names = {f"{k}": flag for k, flag in OPTION_FLAGS.items()}
    try:
        model = make_model(args.env, **options)
    except ParameterError as exc:
        flag = names.get(exc.parameter)
        if flag is None:
            raise
        raise ParameterError(flag, exc.condition, exc.value) from None
    slender = model.config.plant.value == "slender"
    kinds = args.policies or ([k.value for k in PolicyKind] if slender
                              else ["zero", "lqr", "lqg"])
    policies = []
    for name in kinds:
        try:
            policies.append(make_policy(name, model, hold=args.hold if slender else None))
        except ParameterError as exc:
            if exc.parameter == "policy":
                raise ParameterError("--policies", exc.condition, name) from None
            raise
    if args.linear_policy:
        import numpy as np

        try:
            with np.load(args.linear_policy) as f:
                K = np.asarray(f["K"], dtype=float)
        except (OSError, KeyError, ValueError) as exc:
            raise ParameterError("--linear-policy", f"cannot be read as an .npz with K ({exc})",
                                 args.linear_policy) from None
        if K.shape != (model.n_u, model.n_y):
            raise ParameterError("--linear-policy", f"K must have shape {(model.n_u, model.n_y)}",
                                 K.shape)
        policies.append(LinearPolicy(K, model.measurement_scale,
                                     np.asarray(model.config.u_max), name="ars-linear"))
    ev = evaluate(policies, model, args.episodes, args.seed)
    if args.overwrite and target.exists():
        shutil.rmtree(target)
    target.mkdir(parents=True, exist_ok=True)
    table = ev.table_markdown()
    atomic_write_text(target / "table.md", f"# {args.env}: {args.episodes} episodes from seed "
                      f"{args.seed}\n\n{table}")
    atomic_write_text(target / "episodes.csv", ev.table_csv())
    atomic_write_text(target / "evaluation.json", ev.to_json())
    ev.figure(target / "evaluation.png")
    sys.stdout.write(table)
    print(f"wrote table.md, episodes.csv, evaluation.json, evaluation.png to {target}")
    return 0


__all__ = ["DEFAULT_ENV", "OPTION_FLAGS", "add_parser", "run"]
