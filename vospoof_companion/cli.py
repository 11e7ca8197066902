"""Command line: `vospoof-companion SUBCOMMAND ...`. Only argument parsing and wiring live here."""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vospoof_companion import __version__
from vospoof_companion.camera.frames import FrameSourceError
from vospoof_companion.config import ConfigError, load_config
from vospoof_companion.config.build import detector_params
from vospoof_companion.config.loader import Config, describe_source
from vospoof_companion.detection.params import DetectorParams, ParamError

if TYPE_CHECKING:
    from vospoof_companion.install.steps import Step

log = logging.getLogger("vospoof_companion")


@dataclass(frozen=True)
class Flag:
    """A command-line flag that sets one config (or scenario) key: one row per flag, as mavlink-router
    declares its options, so the flag, how it parses and the key it sets stand in one place."""

    flag: str  # "--connect"
    parse: Callable[[str], Any]
    key: str  # the dotted key it sets, e.g. mavlink.connect
    help: str
    metavar: str | None = None
    choices: tuple[str, ...] | None = None

    @property
    def dest(self) -> str:
        return self.flag.removeprefix("--").replace("-", "_")


CONNECT = (
    "MAVLink connection (pymavlink string), e.g. udp:0.0.0.0:14550, tcp:127.0.0.1:5760, /dev/ttyAMA0,921600"
)
RUN_FLAGS = (
    Flag("--connect", str, "mavlink.connect", CONNECT),
    Flag("--baud", int, "mavlink.baud", "serial baud rate when --connect has none"),
)
CHECK_FLAGS = (Flag("--connect", str, "mavlink.connect", "MAVLink connection, as for run"),)
REPLAY_FLAGS = (
    Flag(
        "--clock-offset",
        float,
        "camera.clock_offset_s",
        "seconds to add to the frame times to put them on the telemetry's clock "
        "(default: estimated from the camera's rotation against ATTITUDE yaw)",
        metavar="S",
    ),
)
SIMULATE_FLAGS = (  # scenario keys (vospoof_companion/sim/scenarios/defaults.yaml)
    Flag("--angle", float, "spoof.rotation_deg", "spoof.rotation_deg: GPS course turned clockwise by this"),
    Flag("--speed-ratio", float, "spoof.speed_ratio", "spoof.speed_ratio: GPS speed / true speed"),
    Flag("--onset", float, "spoof.onset_s", "spoof.onset_s: seconds after the start"),
    Flag("--speed", float, "flight.speed_mps", "flight.speed_mps"),
    Flag("--altitude", float, "flight.agl_m", "flight.agl_m"),
    Flag("--gps-noise", float, "gps.sigma_m", "gps.sigma_m (Gauss-Markov)"),
    Flag(
        "--camera-clock-offset",
        float,
        "camera.clock_offset_s",
        "camera.clock_offset_s: frames stamped S seconds later than the autopilot's clock",
        metavar="S",
    ),
    Flag("--seed", int, "seed", "seed: of every random draw of the flight"),
    Flag(
        "--autopilot",
        str,
        "autopilot",
        "whose HEARTBEAT the tlog carries (ardupilot)",
        choices=("ardupilot", "px4"),
    ),
)


def add_flags(p: argparse.ArgumentParser, flags: Sequence[Flag], set_help: str = "any config key") -> None:
    """The table's flags, and `--set KEY=VALUE` for any other key."""
    for f in flags:
        p.add_argument(f.flag, type=f.parse, help=f.help, metavar=f.metavar, choices=f.choices)
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help=set_help)


def overrides(args: argparse.Namespace, flags: Sequence[Flag] = ()) -> dict[str, Any]:
    """`--set` overrides, then each flag given (a flag wins over a `--set` of its own key)."""
    from vospoof_companion.config.loader import parse_set

    out = parse_set(args.set or [])
    for f in flags:
        value = getattr(args, f.dest)
        if value is not None:
            out[f.key] = value
    return out


def setup_logging(verbose: bool) -> None:
    """Log to stderr; no timestamps under systemd (journald adds its own)."""
    fmt = (
        "%(levelname)s %(name)s: %(message)s"
        if os.environ.get("JOURNAL_STREAM")
        else "%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    logging.basicConfig(level=logging.DEBUG if verbose else logging.INFO, format=fmt, stream=sys.stderr)


def output_dir(path: str | Path, flag: str) -> Path:
    """A directory to write into, made if needed; a clear error (not a traceback) when it cannot be."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ConfigError(f"{flag} {p}: exists and is not a directory")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError(f"{flag} {p}: cannot make this directory: {e.strerror or e}") from e
    if not os.access(p, os.W_OK):
        raise ConfigError(f"{flag} {p}: not writable")
    return p


def output_file(path: str | Path, flag: str) -> Path:
    """A file to write at the end of a long run: its directory checked first."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{flag} {p}: is a directory; give a file name")
    if not p.parent.is_dir():
        raise ConfigError(f"{flag} {p}: the directory {p.parent} does not exist")
    if not os.access(p.parent, os.W_OK):
        raise ConfigError(f"{flag} {p}: {p.parent} is not writable")
    return p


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


def cmd_simulate(args: argparse.Namespace) -> int:
    from vospoof_companion.replay.progress import Progress
    from vospoof_companion.sim.scenario import load_scenario
    from vospoof_companion.sim.simulate import simulate

    sc = load_scenario(args.scenario, overrides(args, SIMULATE_FLAGS))
    output_dir(args.out, "--out")
    progress = Progress(f"simulate {sc['name']}")
    flight = simulate(sc, args.out, progress.update)
    progress.done()
    onset = "clean flight" if flight.onset_unix_s is None else f"spoofing from {flight.onset_unix_s:.1f}"
    print(
        f"simulated {sc['name']}: {flight.duration_s:.0f} s, {flight.frames} frames, {onset}\n"
        f"  {flight.tlog}\n  {flight.video} (+ {flight.video.stem}.times.csv)\n  {flight.truth}\n"
        f"replay it: vospoof-companion replay {flight.tlog} --video {flight.video} "
        f"--config {Path(args.out) / 'replay.yaml'} --out {Path(args.out) / 'replay'}"
    )
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    from vospoof_companion.config.build import settings
    from vospoof_companion.replay.replay import replay, summary
    from vospoof_companion.replay.run_dir import is_run_dir

    recorded = is_run_dir(args.tlog)
    if args.video is None and not args.synthetic_camera and not recorded:
        raise ConfigError("replay needs --video FILE or --synthetic-camera (or a recorded run directory)")
    config = args.config
    if config is None and recorded and (Path(args.tlog) / "config.yaml").is_file():
        config = str(Path(args.tlog) / "config.yaml")  # the configuration the run was recorded with
    given = overrides(args, REPLAY_FLAGS)
    source = describe_source(config, given)
    built = settings(load_config(config, given), source, link=False)  # all checked first (offline: no link)
    out = output_dir(args.out or f"replay-{Path(args.tlog).stem}", "--out")
    try:
        result = replay(
            args.tlog,
            built,
            out,
            video=args.video,
            frame_times=args.frame_times,
            synthetic_camera=args.synthetic_camera,
            truth_csv=args.truth,
            plots=not args.no_plots,
        )
    except (FileNotFoundError, FrameSourceError) as e:
        log.error("%s", e)
        return 2
    print(summary(result))
    if result.status == "nothing_judged":
        return 1
    if result.status == "ok":
        print(
            f"wrote {out / 'windows.csv'}, {out / 'events.jsonl'}"
            + ("" if args.no_plots or not result.windows else f", {out / 'report.png'}, {out / 'track.png'}")
        )
    return 0


def cmd_audit(args: argparse.Namespace) -> int:
    from vospoof_companion.audit.audit import run_audit
    from vospoof_companion.audit.table import cells
    from vospoof_companion.replay.progress import Progress

    bar = Progress("audit")
    try:
        a = run_audit(
            [Path(p) for p in args.paths],
            Path(args.out),
            workers=args.workers,
            scheduler=args.scheduler,
            config=Path(args.config) if args.config else None,
            overrides=overrides(args),
            plots=not args.no_plots,
            time_limit_s=args.flight_time_limit,
            progress=lambda done, total: bar.update(done / total, f"{done}/{total} flights"),
        )
    except (FileNotFoundError, ValueError, RuntimeError, OSError) as e:
        bar.done()
        log.error("%s", e)
        return 2
    bar.done()
    declared = [r for r in a.rows if r.declared]
    errors = [r for r in a.rows if r.error]
    print(
        f"{len(a.rows)} flights: {len(declared)} with spoofing declared, {len(errors)} could not be judged, "
        f"{len(a.rows) - len(declared) - len(errors)} clean ({a.replayed} replayed, {a.reused} already "
        "judged with these inputs and this config)"
    )
    for r in declared:
        print(f"DECLARED {r.flight_id}: {cells(r)['declared_at']}")
    for r in errors:
        print(f"NOT JUDGED {r.flight_id}: {r.error}")
    print(f"wrote {Path(args.out) / 'audit.csv'}, {Path(args.out) / 'audit.html'}")
    return a.exit_code


def cmd_calibrate(args: argparse.Namespace) -> int:
    import tempfile

    from vospoof_companion.config.build import settings
    from vospoof_companion.replay.calibrate import calibrate, write_fragment
    from vospoof_companion.replay.run_dir import is_run_dir

    videos = iter(args.video or [])
    flights = [t for t in args.tlogs if not is_run_dir(t)]  # recorded runs bring their own video
    if not args.synthetic_camera and len(args.video or []) != len(flights):
        raise ConfigError(
            f"calibrate needs one --video per tlog that is not a recorded run directory "
            f"({len(flights)} tlogs, {len(args.video or [])} videos), or --synthetic-camera"
        )
    paired = [None if is_run_dir(t) or args.synthetic_camera else next(videos) for t in args.tlogs]
    given = overrides(args)
    source = describe_source(args.config, given)
    cfg = load_config(args.config, given)
    settings(cfg, source, link=False)  # every part checked before anything runs (offline: no link)
    output_file(args.out, "--out")  # before the whole calibration has run, not after
    try:
        with tempfile.TemporaryDirectory() as tmp:
            c = calibrate(
                args.tlogs,
                paired,
                cfg,
                Path(tmp),
                args.false_alarm_rate,
                args.margin,
                synthetic_camera=args.synthetic_camera,
            )
    except (FileNotFoundError, FrameSourceError, ValueError) as e:
        log.error("%s", e)
        return 2
    write_fragment(c, Path(args.out), args.false_alarm_rate, args.margin)
    print(Path(args.out).read_text(), end="")
    print(f"wrote {args.out}")
    return 0


def cmd_render_camera(args: argparse.Namespace) -> int:
    from vospoof_companion.replay.render_video import render_camera

    cfg = load_config(args.config, overrides(args))
    try:
        v = render_camera(args.tlog, cfg, Path(args.out), clock=args.clock, truth_csv=args.truth)
    except (FileNotFoundError, FrameSourceError) as e:
        log.error("%s", e)
        return 2
    print(
        f"rendered {v.frames} frames along {v.truth}, stamped on the {v.clock} clock\n  {v.video} "
        f"(+ {v.video.stem}.times.csv)\n  {v.config}\nreplay it: vospoof-companion replay {args.tlog} "
        f"--video {v.video} --config {v.config} --out {Path(args.out) / 'replay'}"
    )
    return 0


SYSTEM_CONFIG = Path("/etc/vospoof-companion/config.yaml")


def companion_config(args: argparse.Namespace, flags: Sequence[Flag]) -> tuple[Config, str]:
    """The companion's configuration, as `run` and `check` read it (--config, else the system file if
    there, else the defaults; the flags' keys over it), its secrets' file checked first, and how an
    error names it."""
    from vospoof_companion.config.secrets import check_config_secrets

    path = args.config or (SYSTEM_CONFIG if SYSTEM_CONFIG.is_file() else None)
    given = overrides(args, flags)
    check_config_secrets(path, str(path) if path else "defaults")
    return load_config(path, given), describe_source(path, given)


def cmd_run(args: argparse.Namespace) -> int:
    import asyncio
    import signal

    from vospoof_companion.daemon.app import Daemon

    cfg, source = companion_config(args, RUN_FLAGS)
    try:
        daemon = Daemon(cfg, source)  # builds and checks every setting first
    except (FrameSourceError, ConnectionError) as e:
        raise ConfigError(f"{source}: {e}") from e

    async def main_loop() -> None:
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, daemon.stop)
        await daemon.run()

    try:
        asyncio.run(main_loop())
    except ConnectionError as e:
        log.error("%s", e)
        return 1
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    from vospoof_companion.check.run import run_check

    cfg, source = companion_config(args, CHECK_FLAGS)
    try:
        report = run_check(cfg, source, args.seconds)  # builds and checks every setting first
    except FrameSourceError as e:
        raise ConfigError(f"{source}: {e}") from e
    print(report.json() if args.json else report.text())
    return 1 if report.failed else 0


def cmd_bench_sitl(args: argparse.Namespace) -> int:
    from vospoof_companion.bench.sitl import BenchError, BenchOptions, run_bench

    cfg = load_config(args.config, overrides(args))
    o = BenchOptions(
        connect=args.connect,
        daemon_connect=args.daemon_connect,
        altitude_m=args.altitude,
        speed_mps=args.speed,
        clean_s=args.clean_s,
        drag_mps=args.drag_mps,
        drag_north_mps=args.drag_north_mps,
        timeout_s=args.timeout,
        mode=args.mode.upper(),
    )
    try:
        result = run_bench(cfg, o)
    except (BenchError, ConnectionError, OSError) as e:
        log.error("bench-sitl: %s", e)
        return 1
    print(result.table(o))
    return 0 if result.mode_after_s is not None and not result.false_alerts else 1


def cmd_install(args: argparse.Namespace) -> int:
    from vospoof_companion.install.installer import InstallOptions, install_steps

    root = Path(args.root).resolve()
    config = Path(args.config) if args.config else None
    opts = InstallOptions(
        root=root, user=args.user, config=config, start=not args.no_start, preflight=args.preflight
    )
    return _apply_steps("install", root, args.dry_run, lambda: install_steps(opts))


def cmd_uninstall(args: argparse.Namespace) -> int:
    from vospoof_companion.install.installer import uninstall_steps

    root = Path(args.root).resolve()
    return _apply_steps("uninstall", root, args.dry_run, lambda: uninstall_steps(root, args.user, args.purge))


def _apply_steps(what: str, root: Path, dry_run: bool, plan: Callable[[], Sequence[Step]]) -> int:
    """Plan (a bad config is a ConfigError before anything is touched), then print and do each step."""
    import os

    from vospoof_companion.install.steps import InstallError, apply_steps

    if not dry_run and root == Path("/") and os.geteuid() != 0:
        raise ConfigError(f"{what} writes to /etc and manages a system user: run it with sudo (or --dry-run)")
    try:
        apply_steps(plan(), root, dry_run, sys.stdout)
    except InstallError as e:
        log.error("%s: %s", what, e)
        return 1
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from vospoof_companion.daemon.demo import run_demo

    stats = run_demo(args.workdir, autopilot=args.autopilot)
    return 0 if stats.declared else 1


def build_parser() -> argparse.ArgumentParser:
    from vospoof_companion.sim.scenario import shipped_scenarios

    p = argparse.ArgumentParser(prog="vospoof-companion", description=__doc__)
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    _run_options(p)
    p.set_defaults(func=cmd_run)
    sub = p.add_subparsers(dest="command")

    run = sub.add_parser("run", help="the daemon (the default when no subcommand is given)")
    _run_options(run)
    run.set_defaults(func=cmd_run)

    demo = sub.add_parser("demo", help="the daemon, live, against a built-in simulated autopilot (a minute)")
    demo.add_argument("--workdir", help="keep the simulated flight and the daemon's tlog here")
    demo.add_argument(
        "--autopilot",
        choices=["ardupilot", "px4"],
        default="ardupilot",
        help="whose autopilot the simulated one plays (px4: its receiver also flags the spoofing)",
    )
    demo.set_defaults(func=cmd_demo)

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

    sim = sub.add_parser("simulate", help="write a simulated flight: flight.tlog, camera.avi, truth.csv")
    sim.add_argument(
        "scenario",
        help=f'a shipped scenario ({", ".join(shipped_scenarios())}; README.md, "Simulate and replay") '
        "or a scenario YAML file with the keys of vospoof_companion/sim/scenarios/defaults.yaml",
    )
    sim.add_argument("--out", required=True, help="output directory")
    add_flags(sim, SIMULATE_FLAGS, "any scenario key, e.g. camera.fps=15")
    sim.set_defaults(func=cmd_simulate)

    rp = sub.add_parser("replay", help="replay a tlog and a video through the daemon's pipeline")
    rp.add_argument(
        "tlog", help="a tlog, or a run directory the daemon recorded (then nothing else is needed)"
    )
    rp.add_argument(
        "--video", help="the camera's video; frame times from <stem>.times.csv unless --frame-times"
    )
    rp.add_argument("--frame-times", help="frame,time_unix_s CSV")
    rp.add_argument(
        "--synthetic-camera",
        action="store_true",
        help="render frames from the true track: SIMSTATE, else --truth, else the tlog's GPS",
    )
    rp.add_argument("--truth", help="truth.csv for --synthetic-camera")
    rp.add_argument("--config", help="YAML config (the daemon's schema)")
    add_flags(rp, REPLAY_FLAGS, "any config key, e.g. detector.window=15")
    rp.add_argument("--out", help="output directory (default: replay-<tlog stem>)")
    rp.add_argument("--no-plots", action="store_true", help="skip report.png and track.png")
    rp.set_defaults(func=cmd_replay)

    rc = sub.add_parser(
        "render-camera",
        help="render a camera video for a recorded tlog along its true track (SIMSTATE), as a companion "
        "on that flight would have recorded it",
    )
    rc.add_argument("tlog")
    rc.add_argument(
        "--out", required=True, help="output directory: camera.avi, camera.times.csv, replay.yaml"
    )
    rc.add_argument(
        "--clock",
        choices=("record", "telemetry"),
        default="record",
        help="stamp frames on the tlog's record clock (default: as a companion would) or on the telemetry's",
    )
    rc.add_argument("--truth", help="truth.csv to follow when the tlog has no SIMSTATE")
    rc.add_argument("--config", help="YAML config: its camera section (size, fps, stabilized)")
    add_flags(rc, (), "any config key, e.g. camera.fps=15")
    rc.set_defaults(func=cmd_render_camera)

    au = sub.add_parser(
        "audit",
        help="judge every flight of a fleet (replay, in parallel): audit.csv, audit.html; "
        "exit 0 clean, 1 spoofing declared, 2 a flight could not be judged",
    )
    au.add_argument(
        "paths",
        nargs="+",
        metavar="PATH",
        help="a flight directory, a tlog (its video by stem), or a directory searched for them",
    )
    au.add_argument("--out", default="audit", help="output directory (default: audit)")
    au.add_argument("--workers", type=int, help="local worker processes (default: the number of cores)")
    au.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="a Dask distributed scheduler, e.g. tcp://10.0.0.5:8786, instead of the local pool "
        "(needs the fleet extra; the workers must see the fleet and --out at the same paths)",
    )
    au.add_argument(
        "--config", help="YAML config over each flight's own (its camera), e.g. calibrated thresholds"
    )
    add_flags(au, (), "any config key, over both")
    au.add_argument("--no-plots", action="store_true", help="skip each flight's report.png and track.png")
    au.add_argument(
        "--flight-time-limit",
        type=float,
        default=3600.0,
        metavar="S",
        help="a flight still being judged after S seconds is a row saying so (local workers; default 3600)",
    )
    au.set_defaults(func=cmd_audit)

    cal = sub.add_parser(
        "calibrate", help="fit thresholds and references to an airframe from its clean flights"
    )
    cal.add_argument(
        "tlogs",
        nargs="+",
        metavar="TLOG",
        help="clean flights (GPS genuine throughout): tlogs or recorded runs",
    )
    cal.add_argument("--video", action="append", help="the camera's video, one per tlog, in order")
    cal.add_argument("--synthetic-camera", action="store_true", help="as in replay, for benches")
    cal.add_argument("--config", help="YAML config (the daemon's schema)")
    add_flags(cal, ())
    cal.add_argument(
        "--false-alarm-rate",
        type=float,
        default=0.0,
        help="accepted fraction of clean windows over a threshold (default 0: the largest clean value)",
    )
    cal.add_argument("--margin", type=float, default=1.25, help="threshold = margin x the quantile")
    cal.add_argument("--out", required=True, metavar="FRAGMENT.yaml", help="the config fragment to write")
    cal.set_defaults(func=cmd_calibrate)

    chk = sub.add_parser(
        "check", help="preflight: camera, link, streams, GPS, compass against camera, disk, failsafe"
    )
    chk.add_argument("--config", help=f"YAML config (default: {SYSTEM_CONFIG} when it exists)")
    add_flags(chk, CHECK_FLAGS)
    chk.add_argument(
        "--seconds", type=float, default=20.0, help="how long to watch (turn the drone by hand meanwhile)"
    )
    chk.add_argument("--json", action="store_true", help="the result as one JSON object")
    chk.set_defaults(func=cmd_check)

    bench = sub.add_parser(
        "bench-sitl", help="fly a running ArduPilot SITL in GUIDED, drag its GPS, time the declaration"
    )
    bench.add_argument("--connect", default="tcp:127.0.0.1:5760", help="SITL's ground-station port")
    bench.add_argument(
        "--daemon-connect", default="tcp:127.0.0.1:5762", help="SITL's port for the daemon (SERIAL1)"
    )
    bench.add_argument("--config", help="YAML config (configs/sitl.yaml); camera and failsafe are set here")
    add_flags(bench, ())
    bench.add_argument("--altitude", type=float, default=40.0, help="take-off altitude, m")
    bench.add_argument("--speed", type=float, default=5.0, help="GUIDED speed north, m/s")
    bench.add_argument("--clean-s", type=float, default=60.0, help="seconds of flight before the glitch")
    bench.add_argument("--drag-mps", type=float, default=2.0, help="GPS drag east, m/s (SIM_GPS1_GLTCH_Y)")
    bench.add_argument("--drag-north-mps", type=float, default=0.0, help="GPS drag north (SIM_GPS1_GLTCH_X)")
    bench.add_argument("--timeout", type=float, default=90.0, help="seconds to wait after the glitch starts")
    bench.add_argument("--mode", default="ALT_HOLD", help="the failsafe mode the daemon switches to")
    bench.set_defaults(func=cmd_bench_sitl)

    ins = sub.add_parser(
        "install",
        help="install the daemon as a systemd service: user, config, state directory, unit; start it",
    )
    ins.add_argument("--config", help="the config to install (default: keep the installed one, or a starter)")
    _install_options(ins)
    ins.add_argument("--no-start", action="store_true", help="write everything, do not enable or start")
    ins.add_argument(
        "--preflight",
        action="store_true",
        help="run `check` before every start (ExecStartPre): a failing check keeps the service from starting",
    )
    ins.set_defaults(func=cmd_install)

    uni = sub.add_parser("uninstall", help="remove what install made; the recordings are kept")
    _install_options(uni)
    uni.add_argument("--purge", action="store_true", help="also remove the config and the system user")
    uni.set_defaults(func=cmd_uninstall)
    return p


def _install_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--user", default="vospoof", help="the system user the service runs as (default vospoof)")
    p.add_argument("--root", default="/", help="work under this directory instead of / (an image, a test)")
    p.add_argument("--dry-run", action="store_true", help="print every file and command, change nothing")


def _run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", help=f"YAML config (default: {SYSTEM_CONFIG} when it exists)")
    add_flags(p, RUN_FLAGS, "any config key, e.g. failsafe.action=none")


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging(args.verbose)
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
