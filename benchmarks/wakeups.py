"""What a thread's wake-up costs on this machine, doing nothing else: a thread blocked in `select` on a
UDP socket, woken by one datagram at a time at a given rate, reads it and waits again (the daemon's
MAVLink reader does this for each message; its camera thread wakes for each frame, and its loop for
each hand-off from either). The thread's CPU time (`time.pthread_getcpuclockid`) over `--seconds`,
as a share of one core and per wake-up: the floor under the daemon's per-message and per-frame costs.

Then the daemon's two other kinds of waiting, each the way it was and the way it is, on the same
thread-CPU clock: a thread pacing itself at 30 Hz (the file camera, `camera/live.py`: a timed
`Event.wait`, against `pause`'s `time.sleep`), and a thread fed 60 items a second through a queue (the
recorder's writer, `daemon/recording.py`: a timed `get` an item, against `take_queued`'s nap).

Run: python benchmarks/wakeups.py [--rates 30,45,100] [--seconds S]
Last line: one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import json
import queue
import select
import socket
import threading
import time
from collections.abc import Callable
from typing import Any

from vospoof_companion.camera.live import pause
from vospoof_companion.daemon.recording import WRITER_NAP_S, take_queued


def woken(rate_hz: float, seconds: float) -> tuple[int, float]:
    """(wake-ups, the woken thread's CPU seconds) for datagrams sent at `rate_hz` for `seconds`."""
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.setblocking(False)
    stop = threading.Event()
    count = [0]

    def read() -> None:
        while not stop.is_set():
            ready, _, _ = select.select([rx], [], [], 0.2)
            if ready:
                try:
                    rx.recvfrom(2048)
                    count[0] += 1
                except BlockingIOError:
                    pass

    t = threading.Thread(target=read, daemon=True)
    t.start()
    assert t.ident is not None
    clock = time.pthread_getcpuclockid(t.ident)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        tx.sendto(b"x", rx.getsockname())  # the thread runs, its first wake-up outside the count
        time.sleep(0.2)
        n0, c0 = count[0], time.clock_gettime(clock)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            tx.sendto(b"x" * 40, rx.getsockname())  # an ATTITUDE's size
            time.sleep(1.0 / rate_hz)
        time.sleep(0.1)
        n, cpu = count[0] - n0, time.clock_gettime(clock) - c0
    stop.set()
    t.join()
    rx.close()
    return n, cpu


def thread_cpu(body: Callable[[threading.Event], None], seconds: float) -> float:
    """The CPU seconds a thread running `body(stop)` takes over `seconds` (after a 0.2 s start)."""
    stop = threading.Event()
    t = threading.Thread(target=body, args=(stop,), daemon=True)
    t.start()
    assert t.ident is not None
    clock = time.pthread_getcpuclockid(t.ident)
    time.sleep(0.2)
    c0 = time.clock_gettime(clock)
    time.sleep(seconds)
    cpu = time.clock_gettime(clock) - c0
    stop.set()
    t.join()
    return cpu


def paced(rate_hz: float, seconds: float, sleep: bool) -> float:
    """A thread waiting for each frame's due time, `rate_hz` a second: by `pause` (sleep) or by a timed
    `Event.wait` (as the file camera did)."""

    def body(stop: threading.Event) -> None:
        due = time.monotonic()
        while not stop.is_set():
            due += 1.0 / rate_hz
            wait = due - time.monotonic()
            if wait > 0 and sleep:
                pause(stop, wait)
            elif wait > 0:
                stop.wait(wait)

    return thread_cpu(body, seconds)


def fed(rate_hz: float, seconds: float, batched: bool) -> float:
    """A thread taking items put on a queue `rate_hz` a second: in batches (`take_queued`) or by a timed
    `get` an item (as the recorder's writer did)."""
    q: queue.Queue[tuple[str, Any]] = queue.Queue(2000)

    def body(stop: threading.Event) -> None:
        while not stop.is_set():
            if batched:
                take_queued(q, WRITER_NAP_S)
            else:
                try:
                    q.get(timeout=1.0)
                except queue.Empty:
                    pass

    done = threading.Event()

    def feed() -> None:
        while not done.is_set():
            q.put_nowait(("msg", None))
            time.sleep(1.0 / rate_hz)

    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    cpu = thread_cpu(body, seconds)
    done.set()
    feeder.join()
    return cpu


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rates", default="30,45,100", help="wake-ups a second, comma-separated")
    ap.add_argument("--seconds", type=float, default=10.0)
    args = ap.parse_args()
    fig: dict[str, float] = {}
    for rate in (float(r) for r in args.rates.split(",")):
        n, cpu = woken(rate, args.seconds)
        share, each_us = cpu / args.seconds, cpu / max(1, n) * 1e6
        print(
            f"{rate:g} wake-ups a second: {n} in {args.seconds:g} s, {share:.3%} of one core, "
            f"{each_us:.0f} us each"
        )
        fig[f"wakeup_{rate:g}hz_core_share"] = round(share, 5)
        fig[f"wakeup_{rate:g}hz_us"] = round(each_us, 1)
    for name, was, now in (
        ("pacing_30hz", lambda: paced(30, args.seconds, False), lambda: paced(30, args.seconds, True)),
        ("queue_60hz", lambda: fed(60, args.seconds, False), lambda: fed(60, args.seconds, True)),
    ):
        before, after = was() / args.seconds, now() / args.seconds
        print(f"{name}: {before:.3%} of one core the way it was, {after:.3%} now")
        fig[f"{name}_was_core_share"], fig[f"{name}_core_share"] = round(before, 5), round(after, 5)
    print(json.dumps(fig))


if __name__ == "__main__":
    main()
