"""The camera as the navigation source against a real ArduCopter SITL: does the failsafe bring it home?

    SITL_BINARY=/path/to/arducopter SITL_DEFAULTS=/path/to/copter.parm \\
        unshare -n sh -c 'ip link set lo up; exec .venv/bin/python benchmarks/sitl_nav.py'

Everything on 127.0.0.1 inside the network namespace (SITL's TCP ports bind every interface). For each
case a fresh SITL (eeprom wiped, wind 5 m/s) is started, this process is its ground station on SERIAL0
(tcp 5760) and runs the daemon on SERIAL1 (5762) with the synthetic camera (rendered along SIMSTATE,
where the vehicle truly is): GUIDED take-off to 40 m, a 500 m leg north at 10 m/s, a 2 m/s GPS drag east
from mid-leg (SIM_GPS1_GLTCH_Y, kept on). Cases: `camera_nav` with LOITER, `camera_nav` with RTL, and
`mode` ALT_HOLD for comparison; an RC override holds mid-throttle (a pilot's centred sticks) throughout.
From SIMSTATE (the truth): LOITER's drift over the 60 s after it came to rest (the truth within 0.5 m
over 3 s; measured from the start of those 3 s) and its braking distance from 10 m/s before that (from
where the mode was confirmed to where it rested); ALT_HOLD's drift over the 60 s after the mode was
confirmed (it never rests: it drifts with the wind); RTL's landing distance from home. Last line JSON.
`--cases` picks cases; `--trace DIR` writes each case's SIMSTATE, LOCAL_POSITION_NED, EKF_STATUS_REPORT
and the camera's estimates, VO restarts and keyframe yaws (JSONL, wall-clock times) to study.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav
from vospoof_companion.bench.sitl import M_PER_DEG, BenchError, DaemonThread, GroundLink
from vospoof_companion.config.loader import load_config
from vospoof_companion.daemon.app import Daemon
from vospoof_companion.pipeline.events import ReferencesLearned, SpoofingDeclared
from vospoof_companion.sim.sitl import GLITCH_Y

ROOT = Path(__file__).resolve().parents[1]
HOME = (-35.363261, 149.165230, 584.0, 0.0)  # SITL's CMAC
ALT_M, SPEED_MPS, LEG_M, DRAG_MPS, HOLD_S = 40.0, 10.0, 500.0, 2.0, 60.0
REST_M, REST_S, REST_WITHIN_S = 0.5, 3.0, 45.0  # at rest: the truth moved less than 0.5 m in 3 s
PARAMS = {
    "VISO_TYPE": 1,  # MAVLink visual odometry (needs a reboot: set before boot, as defaults)
    "EK3_SRC2_POSXY": 6,
    "EK3_SRC2_VELXY": 6,
    "EK3_SRC2_POSZ": 1,
    "EK3_SRC2_YAW": 1,
    # the camera's velocity error (VO against SIMSTATE in these runs: median 0.1-0.35 m/s, 90 % under
    # 0.6 m/s); at the default 0.1 the EKF rejects it and its variance failsafe lands the vehicle
    "VISO_VEL_M_NSE": 0.5,
    "SIM_WIND_SPD": 5,
    "SIM_WIND_DIR": 90,  # from the east: pushes the vehicle west, against the drag
    "SERIAL1_PROTOCOL": 2,
    "ARMING_CHECK": 0,  # VisOdom is not healthy on the ground: the camera has no height to scale by
}
GCS_STREAMS = (
    (mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 5.0),
    (mav.MAVLINK_MSG_ID_SIMSTATE, 10.0),
    (mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 5.0),
    (mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 2.0),
)
TRACED = frozenset(
    {"SIMSTATE", "LOCAL_POSITION_NED", "EKF_STATUS_REPORT", "GPS_GLOBAL_ORIGIN", "GPS_RAW_INT"}
)

CASES = {"loiter": ("camera_nav", "LOITER"), "rtl": ("camera_nav", "RTL"), "alt_hold": ("mode", "ALT_HOLD")}


@dataclass
class Truth:
    lat: float = math.nan
    lon: float = math.nan


class Ground(GroundLink):
    """The bench's ground station, with SIMSTATE (the truth) and streams asked for on its own link."""

    def __init__(self, connect: str) -> None:
        super().__init__(connect, time.time)
        self.truth = Truth()
        self.history: list[tuple[float, Truth]] = []  # the last seconds of truth, for the speed
        self.autopilot_said: list[str] = []  # the autopilot's own STATUSTEXTs (EKF, failsafes, landing)
        self.trace: list[dict[str, Any]] | None = None  # --trace: what the autopilot said, with time

    def _note(self, m: Any) -> None:
        super()._note(m)
        if m.get_type() == "SIMSTATE":
            self.truth = Truth(m.lat / 1e7, m.lng / 1e7)
            now = time.time()
            self.history = [h for h in self.history if h[0] >= now - REST_S - 1.0] + [(now, self.truth)]
        elif m.get_type() == "STATUSTEXT" and m.get_srcComponent() == 1:
            self.autopilot_said.append(f"{time.time():.1f} {m.text}")
        if self.trace is not None and m.get_type() in TRACED and m.get_srcComponent() == 1:
            self.trace.append({"t": time.time(), **m.to_dict()})

    def at_rest(self) -> bool:
        """The truth moved less than REST_M over the last REST_S (braked and settled, not the moment an
        overshoot turns back)."""
        now = time.time()
        span = [h for h in self.history if h[0] >= now - REST_S]
        if not span or now - span[0][0] < 0.9 * REST_S:
            return False
        return max(metres(span[0][1], t) for _, t in span) < REST_M

    def streams(self) -> None:
        """ArduCopter's default stream rates are 0: the ground station asks for what it reads."""
        for msg_id, hz in GCS_STREAMS:
            self.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)

    def sticks(self) -> None:
        self.conn.mav.rc_channels_override_send(*self.target, 1500, 1500, 1500, 1500, 0, 0, 0, 0)


def each(*calls: Callable[[], object]) -> Callable[[], None]:
    """One callable for `GroundLink.pump`'s `every` that makes each of `calls` in turn."""

    def run() -> None:
        for call in calls:
            call()

    return run


def metres(a: Truth, b: Truth) -> float:
    dn = (b.lat - a.lat) * M_PER_DEG
    de = (b.lon - a.lon) * M_PER_DEG * math.cos(math.radians(a.lat))
    return math.hypot(dn, de)


def start_sitl(binary: str, defaults: str, work: Path) -> subprocess.Popen[bytes]:
    extra = work / "bench.parm"
    extra.write_text("".join(f"{k} {v}\n" for k, v in PARAMS.items()))
    home = ",".join(str(x) for x in HOME)
    cmd = [
        binary,
        "--model",
        "+",
        "--speedup",
        "1",
        "-w",
        "--home",
        home,
        "--defaults",
        f"{defaults},{extra}",
    ]
    return subprocess.Popen(cmd, cwd=work, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def fly(binary: str, defaults: str, action: str, mode: str, trace: Path | None) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as d:
        work = Path(d)
        sitl = start_sitl(binary, defaults, work)
        try:
            time.sleep(1.0)
            gcs = Ground("tcp:127.0.0.1:5760")
            if trace is not None:
                gcs.trace = []
            sent: list[dict[str, Any]] = []
            try:
                return _fly(gcs, work, action, mode, sent)
            finally:
                if trace is not None:
                    _write_trace(trace, f"{action}-{mode}", gcs.trace or [], sent)
        finally:
            sitl.terminate()
            sitl.wait(10)


def _write_trace(trace: Path, name: str, heard: list[dict[str, Any]], sent: list[dict[str, Any]]) -> None:
    """--trace: what the autopilot said (SIMSTATE, its EKF's position and flags) and what the camera
    estimated, each with the wall time, one JSON object a line, to study a run afterwards."""
    trace.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%H%M%S")
    with (trace / f"{name}-{stamp}.jsonl").open("w") as f:
        for row in sorted(heard + sent, key=lambda r: float(r["t"])):
            f.write(json.dumps(row, default=str) + "\n")


def _trace_estimates(daemon: Daemon, sent: list[dict[str, Any]]) -> None:
    """Each estimate the camera_nav link sends, with the wall time and the scale it was carried by."""
    link = daemon.camera_nav
    if link is None:
        return
    nav = link.nav
    at = nav.at

    def traced(t: float) -> Any:
        est = at(t)
        if est is not None:
            sent.append({"t": time.time(), "mavpackettype": "ESTIMATE", "scale": nav._scale, **vars(est)})
        return est

    nav.at = traced  # type: ignore[method-assign]
    track = nav.track

    def tracked(r: Any) -> None:
        if r.problem or (
            r.keyframe is not None and (r.keyframe.step is None or r.keyframe.step.quality.degraded)
        ):
            sent.append({"t": time.time(), "mavpackettype": "VO", "frame_s": r.time_s, "problem": r.problem})
        track(r)

    nav.track = tracked  # type: ignore[method-assign]
    keyframe = nav.keyframe

    def keyframed(kf: Any) -> None:
        sent.append(
            {"t": time.time(), "mavpackettype": "KEYFRAME", "time_s": kf.time_s, "yaw_deg": kf.yaw_deg}
        )
        keyframe(kf)

    nav.keyframe = keyframed  # type: ignore[method-assign]


def _fly(gcs: Ground, work: Path, action: str, mode: str, sent: list[dict[str, Any]]) -> dict[str, Any]:
    if not gcs.pump(60.0, lambda: gcs.custom_mode is not None):
        raise BenchError("no HEARTBEAT from SITL")
    gcs.pump(15.0, every=gcs.streams)  # the boot, and its mode reset, pass
    home = gcs.truth
    cfg = load_config(ROOT / "configs" / "sitl.yaml")
    fs = "camera_nav_mode" if action == "camera_nav" else "mode"
    cfg["failsafe"] = {**cfg["failsafe"], "action": action, fs: mode}
    # no video: encoding it takes CPU the pipeline needs on a busy machine (the tlog is still kept)
    cfg["record"] = {**cfg["record"], "dir": str(work / "runs"), "video": False}
    daemon = Daemon(cfg, "sitl_nav")
    _trace_estimates(daemon, sent)
    runner = DaemonThread(daemon)
    runner.start()
    # the machine's load (its cores shared): a starved pipeline sends late, irregular frames
    out: dict[str, Any] = {"action": action, "mode": mode, "load_at_start": os.getloadavg()[0]}
    try:
        guided = gcs.mode_number("GUIDED")
        keep = gcs.sticks  # the streams were asked for after the boot (each request waits for its ACK)
        set_guided = each(keep, lambda: gcs.command(mav.MAV_CMD_DO_SET_MODE, 1, guided))
        if not gcs.pump(60.0, lambda: gcs.custom_mode == guided, every=set_guided):
            raise BenchError("no GUIDED")
        arm = each(keep, lambda: gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1))
        if not gcs.pump(60.0, lambda: gcs.armed, every=arm):
            raise BenchError("not armed")
        gcs.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, ALT_M)
        if not gcs.pump(60.0, lambda: gcs.relative_alt_m >= 0.9 * ALT_M, every=keep):
            raise BenchError("no take-off")
        start = gcs.truth
        north = each(keep, lambda: gcs.velocity(SPEED_MPS, 0))
        gcs.pump(60.0, lambda: metres(start, gcs.truth) >= LEG_M / 2, every=north)
        t0 = time.time()
        m_per_deg_lon = M_PER_DEG * math.cos(math.radians(HOME[0]))
        target = gcs.mode_number(mode)

        def attack() -> None:
            keep()
            gcs.param(GLITCH_Y, DRAG_MPS * (time.time() - t0) / m_per_deg_lon)
            if gcs.custom_mode == guided:
                gcs.velocity(SPEED_MPS, 0)

        if not gcs.pump(60.0, lambda: gcs.custom_mode == target, every=attack):
            raise BenchError(f"{mode} not reached in 60 s of drag")
        out["declared_after_s"] = gcs.criticals[0][0] - t0 if gcs.criticals else None
        out["mode_after_s"] = time.time() - t0
        out["drag_started"] = t0  # wall time, to read a --trace by
        at = gcs.truth
        if mode == "RTL":
            gcs.pump(240.0, lambda: not gcs.armed, every=attack)
            out["landed"] = not gcs.armed
            out["from_home_m"] = metres(home, gcs.truth)
            out["from_declaration_m"] = metres(at, gcs.truth)
        else:
            if mode == "LOITER":  # it brakes from 10 m/s first: the hold is measured from where it stopped
                if not gcs.pump(REST_WITHIN_S, gcs.at_rest, every=attack):
                    raise BenchError(f"LOITER did not come to rest in {REST_WITHIN_S:g} s")
                rest_s, rest = next(h for h in gcs.history if h[0] >= time.time() - REST_S)
                out["braking_m"], out["rest_after_s"] = metres(at, rest), rest_s - t0
                gcs.pump(HOLD_S - (time.time() - rest_s), every=attack)
                out["drift_m_60s"] = metres(rest, gcs.truth)
            else:  # ALT_HOLD never rests (it drifts with the wind): from the mode's confirmation
                rest = gcs.truth
                gcs.pump(HOLD_S, every=attack)
                out["drift_m_60s"] = metres(rest, gcs.truth)
        out["said"] = [
            s.text for s in daemon.stats.statustexts if "camera_nav" in s.text or "failsafe" in s.text
        ]
        out["sent_vision"] = daemon.stats.sent["VISION_POSITION_ESTIMATE"]
        out["autopilot_said"] = gcs.autopilot_said[-30:]
        # VO's scale against genuine GPS (the speed reference), learned before the declaration or not
        learned = [e for e in daemon.stats.events if isinstance(e.payload, ReferencesLearned)]
        declared = [e for e in daemon.stats.events if isinstance(e.payload, SpoofingDeclared)]
        out["speed_reference"] = next(
            (
                e.payload.references.get("speed_log_scale")
                for e in learned
                if declared and e.time_s <= declared[0].time_s
            ),
            None,
        )
    finally:
        runner.stop()
        gcs.conn.close()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", default="loiter,rtl,alt_hold", help="which cases, comma-separated")
    ap.add_argument("--trace", type=Path, help="write each case's messages and estimates here (JSONL)")
    args = ap.parse_args()
    binary = os.environ.get("SITL_BINARY")
    if not binary:
        print("SITL_BINARY is not set: nothing to fly (an ArduCopter SITL binary, see sitl/README.md)")
        return 0
    defaults = os.environ.get("SITL_DEFAULTS") or str(
        Path(binary).resolve().parents[3] / "Tools" / "autotest" / "default_params" / "copter.parm"
    )
    results: dict[tuple[str, str], dict[str, Any]] = defaultdict(dict)
    for case in args.cases.split(","):
        action, mode = CASES[case]
        try:
            r = fly(binary, defaults, action, mode, args.trace)
        except BenchError as e:
            r = {"action": action, "mode": mode, "error": str(e)}
        print(json.dumps(r), flush=True)
        results[(action, mode)] = r
    summary = {
        "loiter_drift_m_60s": results[("camera_nav", "LOITER")].get("drift_m_60s"),
        "rtl_landing_from_home_m": results[("camera_nav", "RTL")].get("from_home_m"),
        "alt_hold_drift_m_60s": results[("mode", "ALT_HOLD")].get("drift_m_60s"),
        "loiter_braking_m": results[("camera_nav", "LOITER")].get("braking_m"),
        "declared_after_s": results[("camera_nav", "LOITER")].get("declared_after_s"),
    }
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
