"""Command line: ``trackid fit RECORD``. Parses arguments and calls the library."""
import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from . import __version__
from .params import EI_UIC60
from .record import RecordError, json_ready
from .diagnose_cli import add_command as add_diagnose_command
from .survey_cli import add_commands as add_survey_commands
from .survey_cli import add_fit_options
from .trains import TrainFileError, load_train


def _record_and_train(args):
    """The record named on the command line (its channel flipped with ``--invert``) and its train."""
    from .io import read_record

    record = read_record(args.record)
    if args.invert:
        record = record.inverted(args.channel)
    return record, _train_for(record, args)


def _train_for(record, args):
    if args.train_file:
        return load_train(args.train_file)
    name = args.train or record.metadata.get("train")
    if not name:
        raise RecordError(f"{record.source}: no train named in the record's metadata "
                          "('# train: ID'); give one with --train ID or --train-file FILE")
    return load_train(str(name))


def format_fit(result):
    """The fit as a readable table (units in the headings)."""
    p = result.passage
    lines = [f"record   {result.record}  [channel {result.channel}]",
             f"train    {result.train}, {p.direction}"
             + (" (direction ambiguous: symmetric train; --direction sets it)" if p.ambiguous_direction
                else ""),
             f"speed    {p.speed_m_s:.2f} m/s ({p.speed_m_s * 3.6:.1f} km/h, {p.speed_source}), "
             f"acceleration {p.acceleration_m_s2:+.3f} m/s2",
             ("pattern  no peak pattern matched: the train's elastic lines were correlated "
              "with the record (template)" if p.matched_as == "template" else
              f"pattern  {p.n_matched}/{len(p.axle_order)} axles matched to peaks, "
              f"timing rms {p.timing_rms_m * 1e3:.1f} mm"
              + ("; bogie peaks had merged: matched the bogie centres" if p.matched_as == "bogies"
                 else "")),
             "", f"{'axle':>4} {'vehicle':>7} {'time [s]':>9} {'wheel load [kN]':>16} "
             f"{'se [kN]':>8} {'axle load* [kN]':>16}"]
    for a in result.axles:
        lines.append(f"{a.index:>4} {a.vehicle:>7} {a.time_s:>9.3f} {a.wheel_load_N * 1e-3:>16.1f} "
                     f"{a.wheel_load_se_N * 1e-3:>8.2f} {2e-3 * a.wheel_load_N:>16.1f}"
                     + ("" if a.peak_found else "  (no peak)"))
    lines += ["  * axle load = 2 x wheel load, valid for a symmetrically loaded axle", "",
              f"{'group':<8} {'axles':<9} {'L [m]':>7} {'se':>6} {'k_r [kN/mm]':>12} "
              f"{'k [MN/m2]':>10} {'k*a [kN/mm]':>12} {'z_void [mm]':>12} {'se':>6} {'rms [mm]':>9}"]
    a = result.sleeper_spacing_m

    def row(label, g):
        return (f"{label:<8} {f'{g.axles[0]}-{g.axles[-1]}':<9} {g.L_m:>7.3f} {g.L_se_m:>6.3f} "
                f"{g.stiffness_N_per_m * 1e-6:>12.1f} {g.foundation_modulus_N_per_m2 * 1e-6:>10.1f} "
                f"{g.foundation_modulus_N_per_m2 * a * 1e-6:>12.1f} {g.z_void_m * 1e3:>12.3f} "
                f"{g.z_void_se_m * 1e3:>6.3f} {g.rms_residual_m * 1e3:>9.4f}")

    for ch in (result.channels if len(result.channels) > 1 else ()):
        lines.append(f"channel {ch.name} at x = {ch.sensor_x_m:+.2f} m (axle times "
                     f"{ch.consistency_m * 1e3:.0f} mm RMS off the joint passage)")
        for i, g in enumerate(ch.groups):
            lines.append(row(str(i), g))
            if g.alone is not None:
                lines.append(f"{'  alone':<8} {'':<9} {g.alone.L_m:>7.3f} {g.alone.L_se_m:>6.3f} "
                             f"{g.alone.stiffness_N_per_m * 1e-6:>12.1f} {'':>10} {'':>12} "
                             f"{g.alone.z_void_m * 1e3:>12.3f} {g.alone.z_void_se_m * 1e3:>6.3f}")
        lines.append(row("passage", ch.summary))
    if len(result.channels) <= 1:
        lines += [row(str(i), g) for i, g in enumerate(result.groups)]
        lines.append(row("passage", result.summary))
    else:
        lines.append("  'alone': the same group fitted from its channel by itself")
    lines.append(f"  EI = {result.ei * 1e-6:.2f} MN m2, k_r = 8EI/L^3, k = 4EI/L^4, "
                 f"sleeper spacing a = {a:.2f} m, windows +-{result.window_multiple:.2f} L")
    lines.append(f"solver   {'converged' if result.converged else 'NOT converged'} in "
                 f"{result.iterations} iterations (casadi: {result.solver_status})")
    lines += [f"note     {n}" for n in result.notes]
    lines += [f"WARNING  {w}" for w in result.warnings]
    return "\n".join(lines)


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    raise TypeError(type(o))


def cmd_fit(args):
    from .identify import fit_record

    record, train = _record_and_train(args)
    result = fit_record(record, train, channel=args.channel,
                        ei=EI_UIC60 if args.ei is None else args.ei * 1e6,
                        grouping=args.groups, window=args.window,
                        speed_m_s=args.speed, direction=args.direction,
                        sleeper_spacing_m=args.sleeper_spacing,
                        prior_load_sd_N=None if args.prior_load_sd is None
                        else args.prior_load_sd * 1e3)
    from .plotting import plot_fit

    return emit(args, result.to_dict(), lambda: print(format_fit(result)),
                lambda path: plot_per_channel(path, [c.name for c in result.channels],
                                              lambda name, where: plot_fit(result, where,
                                                                           channel=name)))


def emit(args, doc, show, plot):
    """Print the table (``show``) or the JSON ``doc``, write ``--json PATH``
    and ``--plot PATH``; with ``--json`` alone stdout carries only the JSON.
    ``plot(path)`` may return the list of files it wrote (one figure per
    channel); otherwise it wrote ``path``."""
    if args.json == "-":
        print(json.dumps(json_ready(doc), indent=2, default=_json_default, allow_nan=False))
    else:
        show()
        if args.json:
            with open(args.json, "w", encoding="utf-8") as fh:
                json.dump(json_ready(doc), fh, indent=2, default=_json_default, allow_nan=False)
            print(f"wrote {args.json}")
    if args.plot:
        written = plot(args.plot)
        for path in written if isinstance(written, list) else [args.plot]:
            print(f"wrote {path}", file=sys.stderr if args.json == "-" else sys.stdout)
    return 0


def _void_zone(text):
    """``START:END:DEPTH_MM`` -> (start_m, end_m, depth_m)."""
    try:
        a, b, d = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--void {text!r}: expected START:END:DEPTH_MM, e.g. -1.5:1.5:3.0") from None
    if not b > a or d < 0:
        raise argparse.ArgumentTypeError(f"--void {text!r}: expected END > START and DEPTH >= 0")
    return a, b, d * 1e-3


def _sensor(text):
    """``NAME=X_M`` -> (name, x_m)."""
    name, sep, x = text.partition("=")
    try:
        if not sep or not name:
            raise ValueError
        return name, float(x)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--sensor {text!r}: expected NAME=X_M, e.g. void=0.0") from None


def cmd_simulate(args):
    from .dynamics import OneBeamTrack, simulate_passage, void_zone
    from .dynamics.irregularity import random_profile
    from .elastic import characteristic_length, rail_stiffness
    from .io import write_record
    from .params import TRACK_PARAMETERS
    from .synth import record_with_lvdt_noise

    train = load_train(args.train_file or args.train)
    p = dict(TRACK_PARAMETERS[args.params])
    for key, value, scale in (("foundation_modulus", args.modulus, 1e6),
                              ("foundation_damping", args.damping, 1e6),
                              ("mass_per_length", args.mass, 1.0), ("ei", args.ei, 1e6)):
        if value is not None:
            p[key] = value * scale
    voids = args.void or []
    profile = None if not voids else (lambda x: sum(void_zone(start_m=a, end_m=b, depth_m=d)(x)
                                                  for a, b, d in voids))
    track = OneBeamTrack.from_parameters(p, void_depth=profile)
    sensors = args.sensor or [("deflection", 0.0)]
    names, xs = zip(*sensors)
    irregularity = None
    if args.irregularity:
        irregularity = random_profile(args.irregularity, start_m=min(xs) - 200.0,
                                      end_m=max(xs) + 200.0, seed=args.seed)
    loads = None if args.loads_kN is None else np.asarray(args.loads_kN, float) * 1e3
    print(f"simulating {train.id} at {args.speed:.2f} m/s over {len(xs)} sensor(s) ...",
          file=sys.stderr)
    sim = simulate_passage(track, train, speed_m_s=args.speed,
                           acceleration_m_s2=args.acceleration, wheel_loads_N=loads,
                           unsprung_mass_kg=args.unsprung_mass, sensor_x_m=xs,
                           sampling_rate_hz=args.sampling_rate, dt=args.dt, dx=args.dx,
                           contact=args.contact, irregularity=irregularity)
    L = float(characteristic_length(p["ei"], p["foundation_modulus"]))
    meta = {"train": train.id, "sampling_rate_hz": args.sampling_rate,
            "generator": "trackid simulate (one-beam model, Eq. 1-6)",
            "sim_params": args.params, "sim_ei_MN_m2": p["ei"] * 1e-6,
            "sim_foundation_modulus_MN_m2": p["foundation_modulus"] * 1e-6,
            "sim_foundation_damping_MN_s_m2": p["foundation_damping"] * 1e-6,
            "sim_mass_per_length_kg_m": p["mass_per_length"],
            "sim_L_m": round(L, 6), "sim_stiffness_kN_per_mm": round(float(rail_stiffness(p["ei"], L)) * 1e-6, 4),
            "sim_speed_m_s": args.speed, "sim_acceleration_m_s2": args.acceleration,
            "sim_unsprung_mass_kg": args.unsprung_mass, "sim_contact": args.contact,
            "sim_voids": "; ".join(f"{a:g}..{b:g} m, {d * 1e3:g} mm" for a, b, d in voids) or "none",
            "sim_wheel_loads_kN": " ".join(f"{f * 1e-3:.3f}" for f in sim.inputs["wheel_loads_N"]),
            "sim_irregularity_level": args.irregularity or "none",
            "sim_dt_s": args.dt, "sim_dx_m": args.dx, "seed": args.seed,
            "sim_noise_um": args.noise_um, "sim_hum_um": args.hum_um}
    rec = sim.to_record(names=list(names), metadata=meta)
    rec = record_with_lvdt_noise(rec, rng=np.random.default_rng(args.seed),
                                 white_m=args.noise_um * 1e-6, hum_m=args.hum_um * 1e-6,
                                 quantum_m=args.quantum_um * 1e-6)
    if len(xs) == 1:     # one sensor: a plain single-channel record, no positions
        rec = replace(rec, sensor_x_m={})
    write_record(args.out, rec)
    print(f"wrote {args.out} ({rec.time.size} samples, {len(xs)} channel(s))")
    return 0


def cmd_verify(args):
    from .identify import fit_record
    from .verify import plot_verify, verify_fit

    record, train = _record_and_train(args)
    print("fitting Eq. (10) ...", file=sys.stderr)
    fit = fit_record(record, train, channel=args.channel, speed_m_s=args.speed,
                     direction=args.direction)
    results = []
    for c in fit.channels:
        print(f"channel {c.name}: running the forward model ...", file=sys.stderr)
        results.append(verify_fit(fit, train, channel=c.name, params=args.params,
                                  void_length_m=args.void_length))
    return emit_channels(args, results, lambda res: format_verify(res, args.params), plot_verify)


def emit_channels(args, results, show, plot):
    """:func:`emit` for one result per channel (each has ``channel`` and ``to_dict``):
    one channel as one document, several as a list of documents, the tables
    one after the other, one figure per channel (:func:`plot_per_channel`)."""
    doc = results[0].to_dict() if len(results) == 1 else [r.to_dict() for r in results]
    by_name = {r.channel: r for r in results}
    return emit(args, doc, lambda: print("\n\n".join(map(show, results))),
                lambda path: plot_per_channel(path, list(by_name),
                                              lambda name, where: plot(by_name[name], where)))


def plot_per_channel(path, channels, plot):
    """Call ``plot(channel, file)`` for each channel; the files written.

    One channel is drawn to ``path``; several to ``path`` with ``-CHANNEL``
    before the suffix (``diag.png`` -> ``diag-ref.png``, ``diag-void.png``).
    """
    path = Path(path)
    paths = [str(path) if len(channels) == 1 else
             str(path.with_name(f"{path.stem}-{name}{path.suffix}")) for name in channels]
    for name, where in zip(channels, paths):
        plot(name, where)
    return paths


def cmd_void(args):
    from .identify import fit_record
    from .voids import fit_void, format_void, plot_void

    record, train = _record_and_train(args)
    print("fitting Eq. (10) to every channel ...", file=sys.stderr)
    fit = fit_record(record, train, speed_m_s=args.speed, direction=args.direction)
    channels = args.channels.split(",") if args.channels else None
    unknown = [c for c in channels or () if c not in record.channels]
    if unknown:
        raise RecordError(f"{record.source}: no channel {', '.join(unknown)}; the record has "
                          f"{', '.join(record.channels)}")
    print("fitting the void with the forward model (one simulation per step) ...", file=sys.stderr)
    try:
        res = fit_void(fit, record, train, channels=channels, params=args.params,
                       progress=None if args.quiet else lambda line: print("  " + line, file=sys.stderr))
    except ValueError as exc:
        raise RecordError(str(exc)) from None
    doc = {**res.to_dict(), "fit": fit.to_dict()}
    return emit(args, doc, lambda: print(format_void(res)), lambda path: plot_void(res, record, path))


def format_verify(res, params):
    """The verification as readable lines (units in the text)."""
    from .verify import COMPARE_MARGIN_M

    doc = res.to_dict()
    t_peak, r_peak = res.peak_residual
    tr = doc["track"]
    lines = [f"record   {res.fit.record}  [channel {res.channel}]",
             f"model    one-beam, Eq. (1)-(6): k = {tr['foundation_modulus_MN_per_m2']:.1f} MN/m2 "
             f"(from the fitted L = {res.fit.channel_fit(res.channel).summary.L_m:.3f} m), "
             f"eta = {tr['foundation_damping_MN_s_per_m2']:.3f} MN s/m2, "
             f"m = {tr['mass_per_length_kg_per_m']:.0f} kg/m ({params})"]
    if tr["void"]:
        v = tr["void"]
        lines.append(f"void     {v['depth_mm']:.2f} mm deep over x = {v['start_m']:+.2f}..{v['end_m']:+.2f} m, "
                     "centred on the sensor (length assumed, --void-length)")
    lines += [f"fit      Eq. (10) residual RMS {doc['fit_rms_residual_mm']:.4f} mm (within its windows)",
              f"verify   measured - simulated RMS {doc['rms_residual_mm']:.4f} mm within "
              f"{COMPARE_MARGIN_M:g} m of the axles; largest {r_peak * 1e3:+.4f} mm at t = {t_peak:.3f} s"]
    for w in doc["worst_axles"]:
        where = "ahead of" if w["max_at_m_from_axle"] > 0 else "behind"
        lines.append(f"         axle {w['axle']:>3}: RMS {w['rms_mm']:.4f} mm, largest "
                     f"{w['max_mm']:+.4f} mm {abs(w['max_at_m_from_axle']):.2f} m {where} it")
    return "\n".join(lines)


def _add_record_options(p):
    p.add_argument("record", help="measurement CSV (DESIGN.md section 3)")
    p.add_argument("--train", help="catalogue id (default: the record's '# train:' header)")
    p.add_argument("--train-file", help="TOML file with the catalogue schema")
    p.add_argument("--channel", help="fit this channel alone (default: all channels, jointly)")
    p.add_argument("--invert", action="store_true",
                   help="flip the sign of the channel (for sensors that count downward "
                        "as negative)")
    p.add_argument("--speed", type=float, help="known speed [m/s] instead of the axle pattern")
    p.add_argument("--direction", choices=("forward", "reverse"),
                   help="known direction of travel: forward where the train's first catalogue "
                        "vehicle passes first (default: from the axle pattern; a direction the "
                        "pattern contradicts is warned of)")
    p.add_argument("--json", nargs="?", const="-", metavar="PATH",
                   help="write the JSON result to PATH, or to stdout without PATH")
    p.add_argument("--plot", metavar="PATH", help="write a figure (PNG, PDF, SVG)")


def build_parser():
    parser = argparse.ArgumentParser(
        prog="trackid", description="Track state from track-side rail-deflection records.")
    parser.add_argument("--version", action="version", version=f"trackid {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    add_survey_commands(sub)
    add_diagnose_command(sub)
    fit = sub.add_parser("fit", help="identify wheel loads, track stiffness and void depth "
                                     "(Eq. 10) from one record")
    _add_record_options(fit)
    add_fit_options(fit)
    fit.add_argument("--prior-load-sd", type=float, metavar="KN",
                     help="regularise the wheel loads toward the catalogue's nominal loads "
                          "with this standard deviation [kN] (for one channel over a void)")
    fit.set_defaults(func=cmd_fit)

    sim = sub.add_parser("simulate", help="simulate a train passing the sensors with the "
                                          "one-beam model (Eq. 1-6) and write a record")
    sim.add_argument("--train", default="RBDe560", help="catalogue id (default RBDe560)")
    sim.add_argument("--train-file", help="TOML file with the catalogue schema")
    sim.add_argument("--speed", type=float, required=True, help="speed at the first sensor [m/s]")
    sim.add_argument("--acceleration", type=float, default=0.0, help="[m/s2] (default 0)")
    sim.add_argument("--params", default="paper-table1", help="named track parameters "
                     "(default paper-table1: k 120 MN/m2, eta 0.25 MN s/m2, m 330 kg/m, EI 6.4 MN m2)")
    sim.add_argument("--modulus", type=float, help="foundation modulus k [MN/m2]")
    sim.add_argument("--damping", type=float, help="foundation damping eta [MN s/m2]")
    sim.add_argument("--mass", type=float, help="track mass per metre [kg/m]")
    sim.add_argument("--ei", type=float, help="rail bending stiffness [MN m2]")
    sim.add_argument("--void", type=_void_zone, action="append",
                     help="void zone START:END:DEPTH_MM along the track [m, m, mm]; repeatable")
    sim.add_argument("--sensor", type=_sensor, action="append",
                     help="sensor NAME=X_M (positive in the direction of travel); repeatable; "
                          "default deflection=0")
    sim.add_argument("--loads-kN", type=float, nargs="+", help="wheel load per axle [kN] "
                     "(default: the catalogue's nominal loads)")
    sim.add_argument("--unsprung-mass", type=float, default=1000.0, help="per wheel [kg] (1000)")
    sim.add_argument("--contact", choices=("rigid", "hertz"), default="rigid")
    sim.add_argument("--irregularity", type=int, choices=range(1, 7), metavar="LEVEL",
                     help="random vertical profile of US track level 1-6 (paper 004)")
    sim.add_argument("--noise-um", type=float, default=5.0, help="white noise [um] (5)")
    sim.add_argument("--hum-um", type=float, default=0.0, help="50 Hz mains hum [um] (0)")
    sim.add_argument("--quantum-um", type=float, default=0.0, help="ADC step [um] (0)")
    sim.add_argument("--sampling-rate", type=float, default=2400.0, help="[Hz] (2400)")
    sim.add_argument("--dt", type=float, default=1e-4, help="time step [s] (1e-4)")
    sim.add_argument("--dx", type=float, default=0.05, help="mesh size [m] (0.05)")
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument("--out", required=True, help="record CSV to write")
    sim.set_defaults(func=cmd_simulate)

    ver = sub.add_parser("verify", help="fit a record, run the forward model with the fitted "
                                        "parameters and show what it gets wrong")
    _add_record_options(ver)
    ver.add_argument("--params", default="paper-table1",
                     help="track mass and damping of the forward model (default paper-table1)")
    ver.add_argument("--void-length", type=float, default=3.0,
                     help="void zone length around the sensor when the fit finds a void [m] (3.0)")
    ver.set_defaults(func=cmd_verify)

    void = sub.add_parser("void", help="depth, extent and stiffness of a void from the sensors over "
                                       "it, with the forward model and the loads of the sound track")
    _add_record_options(void)
    void.add_argument("--channels", help="voided channels, comma-separated (default: those the "
                                         "elastic line does not describe or with z_void > 0.2 mm)")
    void.add_argument("--params", default="paper-table1",
                      help="track mass and damping of the forward model (default paper-table1)")
    void.add_argument("--quiet", action="store_true", help="no progress lines")
    void.set_defaults(func=cmd_void)
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (RecordError, TrainFileError, OSError) as exc:
        print(f"trackid: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
