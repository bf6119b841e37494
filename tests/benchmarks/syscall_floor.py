"""The CPU a real-time step costs in system calls alone, with no Python work: the floor under
tests/benchmarks/cpu.py's figure for the autopilot at a given rate.

    python tests/benchmarks/syscall_floor.py [--rates 50,1000] [--seconds 10] [--runs 3]

A peer process stands in for the vehicle: every period it sends the two datagrams a vehicle
sends each step (ODOMETRY's and ACTUATOR_OUTPUT_STATUS's sizes, 238 and 148 bytes as
MAVLink 2 frames with a signature's room) to a loopback UDP socket. This process answers as
the autopilot's loop does, with nothing else: select() until readable, recvfrom() until the
socket is empty, one sendto() of a command's size (SET_ACTUATOR_CONTROL_TARGET, 55 bytes) and
one write() of the records to a tlog file. The figure is this process's CPU time (user +
system, getrusage) per wall second over the window, medians (min, max) over --runs.
"""

from __future__ import annotations

import argparse
import os
import resource
import select
import socket
import statistics
import subprocess
import sys
import tempfile
import time

STATE_BYTES, OUTPUTS_BYTES, COMMAND_BYTES = 238, 148, 55
PEER = f"""\
import socket, sys, time
port, period, seconds = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.setblocking(False)
a, b = bytes({STATE_BYTES}), bytes({OUTPUTS_BYTES})
t, end = time.monotonic(), time.monotonic() + seconds
while t < end:
    s.sendto(a, ("127.0.0.1", port))
    s.sendto(b, ("127.0.0.1", port))
    try:
        while s.recv(2048):
            pass
    except BlockingIOError:
        pass
    t += period
    time.sleep(max(0.0, t - time.monotonic()))
"""


def cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def one(rate: float, seconds: float) -> float:
    """This process's CPU per wall second (%) answering a peer at `rate` Hz for `seconds`."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    settle = 1.0
    peer = subprocess.Popen([sys.executable, "-c", PEER, str(sock.getsockname()[1]), repr(1.0 / rate),
                             repr(seconds + 2 * settle)])
    command = bytes(COMMAND_BYTES)
    with tempfile.TemporaryFile() as tlog:
        fd, start = tlog.fileno(), time.monotonic()
        begin = end = None
        c0 = 0.0
        while peer.poll() is None and time.monotonic() < start + seconds + 3 * settle:
            now = time.monotonic()
            if begin is None and now >= start + settle:
                begin, c0 = now, cpu_s()
            if begin is not None and end is None and now >= begin + seconds:
                end, c1 = now, cpu_s()
            if not select.select([sock], [], [], 0.1)[0]:
                continue
            records, addr = [], None
            try:
                while True:
                    data, addr = sock.recvfrom(2048)
                    records.append(data)
            except BlockingIOError:
                pass
            if addr is not None:
                sock.sendto(command, addr)
                os.write(fd, b"".join(records) + command)
        peer.wait(10)
    sock.close()
    if begin is None or end is None:
        raise SystemExit("syscall_floor: the peer ended before the window did")
    return 100.0 * (c1 - c0) / (end - begin)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rates", default="50,1000", help="control rates, Hz, comma-separated")
    ap.add_argument("--seconds", type=float, default=10.0, help="the window, wall s")
    ap.add_argument("--runs", type=int, default=3)
    a = ap.parse_args()
    for rate in (float(x) for x in a.rates.split(",")):
        figs = [one(rate, a.seconds) for _ in range(a.runs)]
        print(f"{rate:g} Hz: system calls alone {statistics.median(figs):.2f} % of a core "
              f"({min(figs):.2f}-{max(figs):.2f}), {a.runs} runs of {a.seconds:g} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
