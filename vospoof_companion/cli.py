"""Command line: `vospoof-companion SUBCOMMAND ...`. Only argument parsing and wiring live here."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence

from vospoof_companion import __version__
from vospoof_companion.config import ConfigError, load_config
from vospoof_companion.detection.params import DetectorParams, ParamError

log = logging.getLogger("vospoof_companion")


def setup_logging(verbose: bool) -> None:
    """Log to stderr; no timestamps under systemd (journald adds its own)."""
    import os

    fmt = (
        "%(levelname)s %(name)s: %(message)s"
        if os.environ.get("JOURNAL_STREAM")
        else "%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    logging.basicConfig(level=logging.DEBUG if verbose else logging.INFO, format=fmt, stream=sys.stderr)


def detector_params(cfg: dict, source: str) -> DetectorParams:
    try:
        return DetectorParams.from_mapping(cfg["detector"])
    except (ParamError, TypeError, ValueError) as e:
        raise ConfigError(f"{source}: {e}") from e


def cmd_scenarios(args: argparse.Namespace) -> int:
    from vospoof_companion.sim.point_flight import NoiseModel
    from vospoof_companion.sim.point_scenarios import SCENARIOS, count_scenario, format_counts

    cfg = load_config(args.config)
    base = detector_params(cfg, args.config or "defaults")
    names = args.names or list(SCENARIOS)
    unknown = [n for n in names if n not in SCENARIOS]
    if unknown:
        raise ConfigError(f"unknown scenario {unknown[0]!r} (known: {', '.join(SCENARIOS)})")
    noise = NoiseModel() if not args.no_noise else NoiseModel.none()
    if args.calibrate:
        from vospoof_companion.sim.point_scenarios import calibrate_points

        for k in args.windows:
            thr = calibrate_points(DetectorParams(**{**base.__dict__, "window": k}), noise)
            print(
                f"# k = {k}: 1.25 x the peak over 40 clean straight flights\ndetector:\n  window: {k}"
                "\n  thresholds:\n" + "".join(f"    {m}: {v:.4g}\n" for m, v in thr.items())
            )
        return 0
    rows = []
    for name in names:
        for k in args.windows:
            params = DetectorParams(**{**base.__dict__, "window": k})
            rows.append(count_scenario(SCENARIOS[name](), params, noise, args.seed))
    print(format_counts(rows))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="vospoof-companion", description=__doc__)
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = p.add_subparsers(dest="command")

    sc = sub.add_parser("scenarios", help="run the paper's scenarios on point trajectories through the core")
    sc.add_argument("names", nargs="*", help="scenarios to run (default: all)")
    sc.add_argument("--config", help="YAML config (its detector section is used)")
    sc.add_argument("--windows", type=int, nargs="+", default=[9, 15, 21], help="window sizes k")
    sc.add_argument("--seed", type=int, default=1)
    sc.add_argument("--no-noise", action="store_true", help="perfect GPS and VO")
    sc.add_argument(
        "--calibrate",
        action="store_true",
        help="print thresholds calibrated on clean flights with this noise, as a config fragment",
    )
    sc.set_defaults(func=cmd_scenarios)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging(args.verbose)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args))
    except ConfigError as e:
        log.error("configuration: %s", e)
        return 2
    except ParamError as e:
        log.error("parameter: %s", e)
        return 2


if __name__ == "__main__":
    sys.exit(main())
