"""What a thread's wake-up costs on this machine, doing nothing else: a thread blocked in `select` on a
UDP socket, woken by one datagram at a time at a given rate, reads it and waits again (the daemon's
MAVLink reader does this for each message; its camera thread wakes for each frame, and its loop for
each hand-off from either). The thread's CPU time (`time.pthread_getcpuclockid`) over `--seconds`,
as a share of one core and per wake-up: the floor under the daemon's per-message and per-frame costs.

Run: python benchmarks/wakeups.py [--rates 30,45,100] [--seconds S]
Last line: one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import json
import select
import socket
import threading
import time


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
    print(json.dumps(fig))


if __name__ == "__main__":
    main()
