"""``daejnea identify``: the elastic joints and the payload identified from a log."""

from __future__ import annotations

import argparse

from daejnea.cli.common import Command, positive_float


def configure(parser: argparse.ArgumentParser) -> None:
    from daejnea.config.schema import field_default
    from daejnea.identification.motor import DerivativeFilter

    parser.add_argument("log", help="the robot's log: npz or CSV (columns t, q_<joint>, theta_<joint>, tau_<joint>), "
                                    "or a runs.npz of `daejnea simulate`")
    parser.add_argument("--robot", required=True, metavar="PRIOR.toml",
                        help="the prior robot file (its joints name the log's columns; kept where the log says "
                             "nothing)")
    parser.add_argument("--out", default=None, metavar="IDENTIFIED.toml", help="write the identified robot file here")
    parser.add_argument("--run", dest="run_name", default=None, help="the run of a runs.npz (default: its only run)")
    parser.add_argument("--cutoff", type=positive_float, default=field_default(DerivativeFilter, "cutoff"),
                        metavar="HZ",
                        help="the derivative filter's cutoff (a zero-phase windowed sinc of half-width 1 / cutoff; "
                             "default %(default)g Hz)")
    parser.add_argument("--no-losses", action="store_true",
                        help="fit K and B only (no spring damping, no motor friction)")
    parser.add_argument("--no-payload", action="store_true", help="leave the payload at the prior's")


def run(args: argparse.Namespace) -> int:
    from daejnea.identification import identify
    from daejnea.identification.motor import DerivativeFilter
    from daejnea.robots import load_robot

    prior = load_robot(args.robot)
    ident = identify(args.log, prior, run=args.run_name, derivatives=DerivativeFilter(cutoff=args.cutoff),
                     losses=not args.no_losses, payload=not args.no_payload)
    lg = ident.log
    print(f"identify: robot {prior.name}, log {lg.source}" + (f" (run {lg.run})" if lg.run else "")
          + f", {lg.t.size} samples over {lg.duration:.3f} s")
    print("\n".join(ident.table()))
    if args.out is not None:
        path = ident.write(args.out)
        print(f"wrote {path}: try `daejnea info --robot {path}`")
    return 0


COMMAND = Command("identify", "identify the elastic joints (K, B, damping, friction) and the payload from a log",
                  configure, run)
