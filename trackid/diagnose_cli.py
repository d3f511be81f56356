"""``trackid diagnose RECORD``: what the model gets wrong, the named cause and its gain.

Registered by :func:`add_command` on the ``trackid`` command's sub-parsers;
the command only parses arguments and calls :mod:`trackid.diagnose`.
"""
import sys


def cmd_diagnose(args):
    from .cli import _train_for, emit_channels
    from .diagnose import CAUSES, diagnose, format_diagnosis
    from .diagnose_plot import plot_diagnosis
    from .identify import fit_record
    from .io import read_record

    record = read_record(args.record)
    if args.invert:
        record = record.inverted(args.channel)
    train = _train_for(record, args)
    causes = CAUSES if not args.causes else tuple(args.causes.split(","))
    unknown = sorted(set(causes) - set(CAUSES))
    if unknown:
        raise SystemExit(f"trackid diagnose: unknown cause(s) {', '.join(unknown)}; "
                         f"expected some of {', '.join(CAUSES)}")
    print("fitting Eq. (10) ...", file=sys.stderr)
    fit = fit_record(record, train, channel=args.channel, speed_m_s=args.speed,
                     direction=args.direction)
    # every sensor of a joint fit is diagnosed: each sees its own stretch of track
    names = [c.name for c in fit.channels]
    found = []
    for name in names:
        print(f"channel {name}: fitting the extensions ...", file=sys.stderr)
        found.append(diagnose(fit, channel=name, causes=causes, holdout=not args.no_holdout,
                              progress=None if args.quiet else
                              lambda line: print("  " + line, file=sys.stderr)))
    return emit_channels(args, found, format_diagnosis, plot_diagnosis)


def add_command(subparsers):
    """Add ``diagnose`` to the ``trackid`` sub-parsers."""
    from .cli import _add_record_options

    p = subparsers.add_parser(
        "diagnose", help="find what the model gets wrong, name the cause, fit the extended "
                         "model and measure its gain")
    _add_record_options(p)
    p.add_argument("--causes", help="comma-separated cause ids to try (default: all)")
    p.add_argument("--no-holdout", action="store_true",
                   help="skip the held-out-bogie errors (halves the cost)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=cmd_diagnose)
    return p
