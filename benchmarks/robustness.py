"""The daemon's footing under a hostile or broken link, on 127.0.0.1 only, in bounded runs:

- memory with 10^6 frames of distinct unknown message ids (the link reader in this process);
- GPS_RAW_INT lost among 10^6 random bytes, and among 10^5 corrupt frames (bad CRC), one datagram each;
- the daemon's HEARTBEAT under a flood of the vehicle's own ATTITUDE and GLOBAL_POSITION_INT, 50 times
  their rate, from another socket (the largest gap between HEARTBEATs the autopilot saw);
- false declarations over the injected faults (stale copies of the vehicle's fixes, random bytes,
  the flood, impostor autopilots, forged ACKs) on a clean simulated flight;
- a signed link poisoned by someone without the key (`sim/signing_attack.py`): 256 packets from 1/1 with
  the signed flag, a random signature and timestamp 2^48 - 2 (one per link id), and 10 wrong-key packets
  1 ms ahead of the autopilot's stream: the autopilot's genuine messages lost after them (goal 0);
- a soak: the daemon on a long clean flight, resident memory sampled, its slope per minute;
- the fleet audit with one of its two workers SIGKILLed mid-audit (as the OOM killer would): the flights
  whose row was lost (`audit_rows_lost_worker_killed`, goal 0).

Run: python benchmarks/robustness.py [--soak-minutes 10] [--unknown 1000000] [--only-audit]
Last line: one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import struct
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from vospoof_companion.audit.audit import run_audit
from vospoof_companion.daemon.app import Daemon, RunLimits
from vospoof_companion.daemon.loopback import Loopback
from vospoof_companion.mavlink.connection import Reader, local_address, open_link
from vospoof_companion.mavlink.signing import key_from_passphrase
from vospoof_companion.mavlink.tlog import read_tlog
from vospoof_companion.sim.autopilot import SimAutopilot
from vospoof_companion.sim.scenario import load_scenario
from vospoof_companion.sim.signing_attack import genuine_after_poison
from vospoof_companion.sim.simulate import SimulatedFlight, simulate

SPEED = 4.0


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def paced(sock: socket.socket, port: int, datagrams: Any, every: int = 50, pause: float = 0.001) -> None:
    for i, d in enumerate(datagrams):
        sock.sendto(d, ("127.0.0.1", port))
        if i % every == 0:
            time.sleep(pause)  # a fast radio's pace: the kernel's buffer is not what is measured


def reader_run(send: Callable[[int], None], seconds_after: float = 1.0) -> tuple[Reader, list[str], float]:
    """A Reader on udpin while `send(port)` runs; returns it, the kinds delivered and the RSS peak."""
    kinds: list[str] = []
    peak = [rss_mb()]

    async def main() -> Reader:
        link = open_link("udpin:127.0.0.1:0", system_id=1, component_id=191)  # port 0: a free one
        address = local_address(link)
        assert address is not None
        port = address[1]
        reader = Reader(link, asyncio.get_running_loop(), lambda rx, m: kinds.append(m.get_type()))
        reader.start()
        t = threading.Thread(target=send, args=(port,), daemon=True)
        t.start()
        while t.is_alive():
            peak.append(rss_mb())
            await asyncio.sleep(0.5)
        await asyncio.sleep(seconds_after)
        reader.stop()
        link.close()
        return reader

    return asyncio.run(main()), kinds, max(peak)


def unknown_ids(n: int) -> float:
    def send(port: int) -> None:
        def frames() -> Any:
            for i in range(n):
                payload = os.urandom(8)
                head = struct.pack("<BBBBBBB", 0xFD, 8, 0, 0, i & 255, 1, 1) + (100_000 + i).to_bytes(
                    3, "little"
                )
                yield head + payload + b"\0\0"

        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            paced(s, port, frames(), every=200)

    reader, _, peak = reader_run(send)
    print(f"{n} frames of unknown ids: {reader.stats.unknown} counted as unknown, RSS peak {peak:.1f} MB")
    return peak


def gps_loss(junk: Callable[[int], bytes], n_junk: int, junk_per_fix: int) -> float:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    n_fix = n_junk // junk_per_fix

    def send(port: int) -> None:
        def stream() -> Any:
            for i in range(n_fix):
                for j in range(junk_per_fix):
                    yield junk(i * junk_per_fix + j)
                yield bytes(mavlink.MAVLink_gps_raw_int_message(i, 3, 0, 0, 0, 70, 120, 0, 0, 14).pack(mav))

        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            paced(s, port, stream(), every=100)

    _, kinds, _ = reader_run(send)
    got = kinds.count("GPS_RAW_INT")
    return 100.0 * (n_fix - got) / n_fix


def corrupt_frame(i: int) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    b = bytearray(mavlink.MAVLink_attitude_message(i, 0, 0, 0, 0, 0, 0).pack(mav))
    b[-1] ^= 0xFF  # a bad CRC
    return bytes(b)


def flight(tmp: Path, legs: list[list[float]], **extra: Any) -> SimulatedFlight:
    sc = load_scenario("clean", {"camera.width": 320, "camera.height": 240, "flight.legs": legs, **extra})
    return simulate(sc, tmp)


def run_daemon(
    f: SimulatedFlight,
    tmp: Path,
    intruder: Callable[[int, threading.Event], None] | None = None,
    speed: float = SPEED,
) -> tuple[Daemon, SimAutopilot, list[float]]:
    loop = Loopback(
        f,
        speed,
        {
            "gps.latency_s": 0.1 / speed,
            "record.dir": str(tmp / f"runs-{time.monotonic_ns()}"),
            "failsafe.action": "mode",
        },
        limits=RunLimits(run_for_s=f.duration_s / speed + 30, camera_done=True),
        source="robustness",
    )
    stop = threading.Event()
    rss: list[float] = []

    def listening(lb: Loopback) -> None:
        if intruder is not None:
            assert lb.port is not None
            threading.Thread(target=intruder, args=(lb.port, stop), daemon=True).start()

    async def main() -> None:
        async def sample() -> None:
            while True:
                rss.append(rss_mb())
                await asyncio.sleep(5.0)

        t = asyncio.create_task(sample())
        await loop.fly(daemon, listening)
        t.cancel()

    daemon = loop.build()
    try:
        asyncio.run(main())
    finally:
        stop.set()
    return daemon, loop.peers[0], rss


def sender(port: int, system: int = 1, component: int = 1) -> Callable[[Any], None]:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)

    def send(m: Any) -> None:
        sock.sendto(bytes(m.pack(mav)), ("127.0.0.1", port))

    return send


def flood_x50(port: int, stop: threading.Event) -> None:
    """The vehicle's ATTITUDE and GLOBAL_POSITION_INT at about 2000 a second each (their rates x50 and
    more: ~4000 messages a second in all)."""
    send = sender(port)
    i = 0
    while not stop.is_set():
        boot = int((time.monotonic() % 1e5) * 1000)
        send(mavlink.MAVLink_attitude_message(boot, 0, 0, 0, 0, 0, 0))
        send(mavlink.MAVLink_global_position_int_message(boot, 0, 0, 0, 100_000, 0, 0, 0, 0))
        i += 1
        if i % 20 == 0:
            time.sleep(0.01)


def random_bytes(port: int, stop: threading.Event) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        while not stop.wait(0.002):
            s.sendto(os.urandom(64), ("127.0.0.1", port))


def impostors(port: int, stop: threading.Event) -> None:
    other, gimbal = sender(port, 2, 1), sender(port, 1, 154)
    hb = mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4, 3
    )
    while not stop.wait(0.2):
        other(hb)
        gimbal(hb)


def forged_acks(port: int, stop: threading.Event) -> None:
    send = sender(port, 1, 100)
    while not stop.wait(0.05):
        send(mavlink.MAVLink_command_ack_message(mavlink.MAV_CMD_DO_SET_MODE, 0, 0, 0, 1, 191))


def stale_copies(f: SimulatedFlight) -> Callable[[int, threading.Event], None]:
    old = [m for _, m in read_tlog(f.tlog) if m.get_type() == "GPS_RAW_INT"][:200]
    boot0 = next(m.time_boot_ms for _, m in read_tlog(f.tlog) if hasattr(m, "time_boot_ms")) / 1e3

    def run(port: int, stop: threading.Event) -> None:
        send = sender(port)
        stop.wait(1.0 + 20.0 / SPEED)
        for m in old:
            m.time_usec = int((boot0 + (m.time_usec / 1e6 - boot0) / SPEED) * 1e6)
            send(m)
            if stop.wait(0.01):
                return

    return run


def heartbeat_gaps(peer: SimAutopilot) -> float:
    t = [m._timestamp for m in peer.seen.heartbeats]
    return float(np.max(np.diff(t))) if len(t) > 1 else float("inf")


def audit_worker_killed(tmp: Path, flights: int = 6) -> int:
    """Rows lost when a worker of a pool of two is killed mid-audit: flights without a judged row."""
    import shutil
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from fleet import SMALL, kill_a_worker_while_busy

    one = simulate(load_scenario("clean", {**SMALL, "flight.legs": [[0.0, 200.0]]}), tmp / "one").out_dir
    for i in range(flights):
        shutil.copytree(one, tmp / "fleet" / f"f{i}", ignore=shutil.ignore_patterns("replay", "truth*"))
    done, killed = threading.Event(), list[int]()
    killer = threading.Thread(target=kill_a_worker_while_busy, args=(done, killed, tmp / "out"))
    killer.start()
    try:
        a = run_audit([tmp / "fleet"], tmp / "out", workers=2, plots=False)
    finally:
        done.set()
        killer.join()
    lost = flights - sum(1 for r in a.rows if not r.error)
    print(f"audit of {flights} flights, {len(killed)} worker SIGKILLed: {lost} rows lost (goal 0)")
    return lost


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--unknown", type=int, default=1_000_000)
    ap.add_argument("--random-bytes", type=int, default=1_000_000)
    ap.add_argument("--corrupt", type=int, default=100_000)
    ap.add_argument("--soak-minutes", type=float, default=10.0)
    ap.add_argument("--only-audit", action="store_true", help="the audit's figure alone")
    args = ap.parse_args()
    fig: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp_s:
        fig["audit_rows_lost_worker_killed"] = audit_worker_killed(Path(tmp_s))
    if args.only_audit:
        print(json.dumps(fig))
        return
    fig["rss_mb_peak_unknown_ids_1e6"] = round(unknown_ids(args.unknown), 1)
    fig["gps_loss_pct_random_bytes_1e6"] = round(
        gps_loss(lambda i: os.urandom(40), args.random_bytes // 40, 5), 2
    )
    fig["gps_loss_pct_corrupt_frames_1e5"] = round(gps_loss(corrupt_frame, args.corrupt, 5), 2)
    print(
        f"GPS_RAW_INT lost: {fig['gps_loss_pct_random_bytes_1e6']} % among {args.random_bytes} random bytes, "
        f"{fig['gps_loss_pct_corrupt_frames_1e5']} % among {args.corrupt} corrupt frames"
    )
    key = key_from_passphrase("robustness")
    poisoned = {attack: genuine_after_poison(key, attack, n=1000) for attack in ("max", "ahead")}
    fig["signing_poison_messages_lost"] = poisoned["max"].lost
    fig["signing_wrong_key_ahead_messages_lost"] = poisoned["ahead"].lost
    print(
        f"signed link, genuine messages lost of 1000 after the poison: {poisoned['max'].lost} after 256 "
        f"packets at 2^48-2, {poisoned['ahead'].lost} after 10 wrong-key packets 1 ms ahead "
        f"(refused: {poisoned['max'].rejected.total()} and {poisoned['ahead'].rejected.total()})"
    )
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        clean = flight(tmp / "clean", [[0.0, 500.0]])
        declared = {}
        gaps = {}
        cases: dict[str, Callable[[int, threading.Event], None]] = {
            "stale GPS copies": stale_copies(clean),
            "random bytes": random_bytes,
            "flood x50": flood_x50,
            "impostor autopilots": impostors,
            "forged ACKs": forged_acks,
        }
        for name, intruder in cases.items():
            d, peer, _ = run_daemon(clean, tmp, intruder)
            declared[name] = d.stats.declared
            gaps[name] = heartbeat_gaps(peer)
            print(f"{name}: {d.stats.declared} declarations, largest HEARTBEAT gap {gaps[name]:.2f} s")
        fig["heartbeat_max_gap_s_flood_x50"] = round(gaps["flood x50"], 2)
        fig["false_declarations"] = int(sum(declared.values()))
        # the soak: at real time, a flight as long as asked
        minutes = args.soak_minutes
        long = flight(tmp / "long", [[0.0, 10.0 * 60.0 * minutes]])
        d, peer, rss = run_daemon(long, tmp, None, speed=1.0)
        t = np.arange(len(rss)) * 5.0 / 60.0
        half = len(rss) // 4  # after the start-up quarter: the steady state
        slope = float(np.polyfit(t[half:], rss[half:], 1)[0]) if len(rss) - half > 3 else float("nan")
        fig["soak_rss_slope_mb_per_min"] = round(slope, 3)
        fig["soak_minutes"] = minutes
        fig["soak_heartbeat_max_gap_s"] = round(heartbeat_gaps(peer), 2)
        fig["soak_declarations"] = d.stats.declared
        print(
            f"soak {minutes:g} min at real time: RSS {rss[0]:.1f} -> {rss[-1]:.1f} MB, "
            f"slope {slope:.3f} MB/min over the steady state, "
            f"largest HEARTBEAT gap {fig['soak_heartbeat_max_gap_s']} s, "
            f"{d.stats.declared} declarations"
        )
    print(json.dumps(fig))


if __name__ == "__main__":
    main()
