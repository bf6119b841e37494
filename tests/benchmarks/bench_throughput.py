"""Benchmark: lockstep throughput of auv-hil against the ping-pongs beneath it (issue 10, measure first).

    python tests/benchmarks/bench_throughput.py [--runs 3] [--round-trips 5000] [--duration 5] [--profile]

Every figure is the median (with min and max) over --runs, all measured in this one invocation,
two OS processes over UDP on 127.0.0.1 each time:

1. udp        bare UDP ping-pong: a datagram of ODOMETRY's wire size one way, one of
              SET_ACTUATOR_CONTROL_TARGET's size back; round trips/s (the transport's ceiling).
2. pymavlink  one side packs ODOMETRY with pymavlink (MAVLink 2), the other parses it with
              parse_buffer and answers with a packed SET_ACTUATOR_CONTROL_TARGET, parsed back;
              round trips/s (pymavlink's ceiling, no project code).
3. codec      the same through the project: link.messages.Odometry / ActuatorTarget encoded and
              decoded by link.codec.PymavlinkCodec inside link.endpoint.Endpoint (udpout / udpin);
              round trips/s.
4. auv-hil    `python -m autopilot.launch.hil --duration D --run-dir <tmp>` (lockstep, default
              scenario, recording and tlog on): steps/s and the link section of summary.json.

Then the ratios auv-hil / pymavlink, auv-hil / udp and codec / pymavlink (medians).
--profile adds one auv-hil run (the launcher's own commands) with each child under cProfile and
prints each side's top 15 functions by cumulative and by own time.

Known problem, not yet understood: about one invocation in three on this machine stops at the
bare UDP warm-up with "the server never answered" while the server process is alive (seen with
multiprocessing's fork; spawn cannot import this script's functions). Run it again; the next
session on the throughput issue should find the cause before relying on the figures.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import multiprocessing as mp
import pstats
import select
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import link  # noqa: F401  (MAVLINK20 before pymavlink)
from link import messages as m
from link.codec import PymavlinkCodec
from link.endpoint import Endpoint
from link.transport import free_port

from pymavlink.dialects.v20 import common as mavlink2  # isort: skip  (after link: MAVLINK20)

HOST = "127.0.0.1"
READY_TRIES = 200  # warm-up sends (50 ms each) before a server is given up
REPLY_TIMEOUT_S = 1.0  # one round trip; longer is a failure
SERVER_IDLE_S = 2.0  # a server ends after this long without a datagram
CONTROLS = (0.1, -0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
COV_UNKNOWN = [math.nan] + [0.0] * 20  # as link.codec sends it (trailing zeros truncated)
WRAPPER = """\
import cProfile, runpy, sys
mod, out = sys.argv[1], sys.argv[2]
sys.argv = [mod, *sys.argv[3:]]
prof = cProfile.Profile()
prof.enable()
try:
    runpy.run_module(mod, run_name="__main__", alter_sys=True)
finally:
    prof.disable()
    prof.dump_stats(out)
"""

Client = Callable[[int, float], float]  # (round trips, reply timeout s) -> seconds they took


def odometry(i: int) -> m.Odometry:
    return m.Odometry(i * 1e-3, 1.0 + i * 1e-4, 0.5, 5.0, 0.1, 1.5, 0.01, 0.0, 0.02)


def wire_sizes() -> tuple[int, int]:
    """Bytes of one ODOMETRY and one SET_ACTUATOR_CONTROL_TARGET as the project sends them."""
    codec = PymavlinkCodec(1, 1)
    od = codec.encode(odometry(1))
    cmd = codec.encode(m.ActuatorTarget(1e-3, CONTROLS, 1, 1, 1000))
    return len(od), len(cmd)


# ---- servers (the child process of each ping-pong) ------------------------------------------------

def _serve_socket(port: int, limit: int, answer: Callable[[bytes], bytes | None]) -> None:
    """Answer every datagram on HOST:port; ends after `limit` datagrams or SERVER_IDLE_S of quiet."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((HOST, port))
        for _ in range(limit):
            if not select.select([s], [], [], SERVER_IDLE_S)[0]:
                return
            data, addr = s.recvfrom(65535)
            reply = answer(data)
            if reply is not None:
                s.sendto(reply, addr)


def serve_udp(port: int, limit: int, reply_size: int) -> None:
    reply = b"\0" * reply_size
    _serve_socket(port, limit, lambda _data: reply)


def serve_pymavlink(port: int, limit: int, _reply_size: int) -> None:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=191)

    def answer(data: bytes) -> bytes | None:
        msgs = mav.parse_buffer(data) or []
        od = next((x for x in msgs if x.get_type() == "ODOMETRY"), None)
        if od is None:
            return None
        return mav.set_actuator_control_target_encode(od.time_usec, 0, 1, 1, list(CONTROLS)).pack(mav)

    _serve_socket(port, limit, answer)


def serve_codec(port: int, limit: int, _reply_size: int) -> None:
    with Endpoint(f"udpin:{HOST}:{port}", 1, 191) as ep:
        for _ in range(limit):
            got = ep.receive(SERVER_IDLE_S)
            if not got:
                return
            for r in got:
                if isinstance(r.msg, m.Odometry):
                    ep.send(m.ActuatorTarget(r.msg.time_s, CONTROLS, r.system, r.component, r.time_usec))


# ---- clients (this process) -------------------------------------------------------------------------

def _await(s: socket.socket, timeout: float) -> bytes:
    if not select.select([s], [], [], timeout)[0]:
        raise TimeoutError("no reply")
    return s.recvfrom(65535)[0]


def _socket_client(port: int, request: Callable[[int], bytes], check: Callable[[bytes], bool]) -> Client:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.connect((HOST, port))

    def run(n: int, timeout: float) -> float:
        t0 = time.perf_counter()
        for i in range(n):
            s.send(request(i))
            if not check(_await(s, timeout)):
                raise RuntimeError("unexpected reply")
        return time.perf_counter() - t0

    run.close = s.close  # type: ignore[attr-defined]
    return run


def udp_client(port: int, request_size: int) -> Client:
    payload = b"\0" * request_size
    return _socket_client(port, lambda _i: payload, lambda _r: True)


def pymavlink_client(port: int, _request_size: int) -> Client:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)

    def request(i: int) -> bytes:
        o = odometry(i)
        msg = mav.odometry_encode(int(o.time_s * 1e6), 1, 12, o.x, o.y, o.z, m.yaw_to_quaternion(o.yaw),
                                  o.u, o.v, o.w, o.p, o.q, o.r, COV_UNKNOWN, COV_UNKNOWN, 0, 0, 0)
        data = msg.pack(mav)
        mav.seq = (mav.seq + 1) & 0xFF
        return data

    def check(reply: bytes) -> bool:
        return any(x.get_type() == "SET_ACTUATOR_CONTROL_TARGET" for x in mav.parse_buffer(reply) or [])

    return _socket_client(port, request, check)


def codec_client(port: int, _request_size: int) -> Client:
    ep = Endpoint(f"udpout:{HOST}:{port}", 1, 1)

    def one(i: int, timeout: float) -> None:
        ep.send(odometry(i))
        deadline = time.perf_counter() + timeout
        for _ in range(64):  # a reply among other datagrams: bounded in count and time
            if any(isinstance(r.msg, m.ActuatorTarget) for r in ep.receive(timeout)):
                return
            timeout = deadline - time.perf_counter()
            if timeout <= 0:
                break
        raise TimeoutError("no reply")

    def run(n: int, timeout: float) -> float:
        t0 = time.perf_counter()
        for i in range(n):
            one(i, timeout)
        return time.perf_counter() - t0

    run.close = ep.close  # type: ignore[attr-defined]
    return run


PINGPONGS: dict[str, tuple[Callable[[int, int, int], None], Callable[[int, int], Client]]] = {
    "udp": (serve_udp, udp_client),
    "pymavlink": (serve_pymavlink, pymavlink_client),
    "codec": (serve_codec, codec_client),
}


def _warm_up(client: Client, server: Any, kind: str) -> None:
    """Round trips until the server answers (it may not be bound yet), bounded in count."""
    for _ in range(READY_TRIES):
        with contextlib.suppress(TimeoutError, ConnectionRefusedError):  # refused: not bound yet
            client(1, 0.05)
            return
        if not server.is_alive():
            raise ServerDiedError(f"{kind} ping-pong: the server exited with {server.exitcode}")
    raise RuntimeError(f"{kind} ping-pong: the server never answered (exit code {server.exitcode})")


def pingpong(kind: str, n: int, sizes: tuple[int, int], attempts: int = 3) -> float:
    """Round trips/s of one ping-pong of `kind`: n timed round trips after a warm-up. A server
    that dies before answering (its port taken between free_port() and bind) is retried."""
    for attempt in range(attempts):
        try:
            return _pingpong_once(kind, n, sizes)
        except ServerDiedError as e:
            print(f"  {e}; attempt {attempt + 1} of {attempts}", file=sys.stderr)
    raise RuntimeError(f"{kind} ping-pong: no server after {attempts} attempts")


class ServerDiedError(RuntimeError):
    pass


def _pingpong_once(kind: str, n: int, sizes: tuple[int, int]) -> float:
    serve, make_client = PINGPONGS[kind]
    port = free_port(HOST)
    ctx = mp.get_context("fork")
    limit = n + min(n // 10, 500) + READY_TRIES + 10  # every datagram the client may send
    server = ctx.Process(target=serve, args=(port, limit, sizes[1]), daemon=True)
    server.start()
    client = make_client(port, sizes[0])
    try:
        _warm_up(client, server, kind)
        client(min(n // 10, 500), REPLY_TIMEOUT_S)  # untimed: caches, branch predictors, the scheduler
        return n / client(n, REPLY_TIMEOUT_S)
    finally:
        client.close()  # type: ignore[attr-defined]
        _reap(server)


def _reap(proc: Any) -> None:
    proc.join(SERVER_IDLE_S + 3)
    if proc.is_alive():
        proc.kill()
        proc.join(5)


# ---- auv-hil ------------------------------------------------------------------------------------------

def _wait_or_kill(proc: subprocess.Popen, timeout: float) -> int:
    """The child's exit code; SIGTERM (the launcher then stops its own children), then SIGKILL."""
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGTERM)
        try:
            return proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            raise
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def hil_run(duration: float, timeout: float) -> dict[str, Any]:
    """summary.json of one auv-hil lockstep run of `duration` model seconds."""
    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-m", "autopilot.launch.hil", "--duration", str(duration), "--run-dir", d,
               "--timeout", str(timeout)]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            rc = _wait_or_kill(proc, timeout + 15)
        finally:
            err = proc.stderr.read() if proc.stderr else ""  # type: ignore[union-attr]
        if rc != 0:
            raise RuntimeError(f"auv-hil exited with {rc}: {err.strip()[-500:]}")
        return json.loads((Path(d) / "summary.json").read_text())


# ---- profile --------------------------------------------------------------------------------------------

def _profiled(cmd: list[str], out: Path) -> list[str]:
    """[python, -m, mod, *rest] -> the same under cProfile, writing `out`."""
    assert cmd[1] == "-m", cmd
    return [cmd[0], "-c", WRAPPER, cmd[2], str(out), *cmd[3:]]


def profile_hil(duration: float, timeout: float) -> None:
    from autopilot.launch import hil

    args = hil.parser().parse_args(["--duration", str(duration)])
    plan = hil.plan(args)
    with tempfile.TemporaryDirectory() as d:
        run_dir = Path(d)
        sim, ap = hil.commands(args, plan, run_dir, free_port(HOST))
        if "--truth" in ap:
            hil.write_truth(plan, run_dir)
        outs = {"auv-sim": run_dir / "sim.prof", "autopilot": run_dir / "ap.prof"}
        pair = hil.Pair(_profiled(sim, outs["auv-sim"]), _profiled(ap, outs["autopilot"]), run_dir)
        try:
            codes = pair.wait(timeout)
        finally:
            pair.stop()
        summary = json.loads((run_dir / "summary.json").read_text())
        print(f"\nprofile: one auv-hil run under cProfile, exit codes {codes}, "
              f"{summary['steps_per_s']:,.0f} steps/s (profiled)")
        for side, path in outs.items():
            _print_top(side, path)


def _print_top(side: str, path: Path, top: int = 15) -> None:
    if not path.exists():
        print(f"\n{side}: no profile written")
        return
    for key in ("cumulative", "tottime"):
        buf = io.StringIO()
        pstats.Stats(str(path), stream=buf).strip_dirs().sort_stats(key).print_stats(top)
        lines = buf.getvalue().splitlines()
        start = next((i for i, line in enumerate(lines) if "ncalls" in line), 0)
        print(f"\n{side}: top {top} by {key}")
        print("\n".join(line for line in lines[start:] if line.strip()))


# ---- report -------------------------------------------------------------------------------------------

def figure(name: str, values: list[float], unit: str) -> float:
    med = statistics.median(values)
    print(f"{name:10s} {med:10,.0f} {unit}  (min {min(values):,.0f}, max {max(values):,.0f}, "
          f"n={len(values)})")
    return med


def print_link(summaries: list[dict[str, Any]]) -> None:
    keys = ("mean_step_ms", "p99_step_ms", "mean_compute_us", "sent", "received", "lost", "wall_s")
    for i, s in enumerate(summaries):
        lk = s.get("link", {})
        print(f"  run {i + 1}: steps {s.get('steps')}, link " + ", ".join(f"{k} {lk.get(k)}" for k in keys))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=3, help="runs of each figure (default: 3)")
    ap.add_argument("--round-trips", type=int, default=5000, help="per ping-pong run (default: 5000)")
    ap.add_argument("--duration", type=float, default=5.0, help="auv-hil model seconds (default: 5)")
    ap.add_argument("--timeout", type=float, default=300.0, help="wall s per auv-hil run (default: 300)")
    ap.add_argument("--profile", action="store_true", help="also one auv-hil run under cProfile")
    args = ap.parse_args()
    sizes = wire_sizes()
    print(f"datagrams: ODOMETRY {sizes[0]} B, SET_ACTUATOR_CONTROL_TARGET {sizes[1]} B; "
          f"{args.runs} runs each, {args.round_trips} round trips per ping-pong run, "
          f"auv-hil {args.duration:g} s model time")
    rates: dict[str, list[float]] = {kind: [] for kind in PINGPONGS}
    summaries: list[dict[str, Any]] = []
    for _ in range(args.runs):  # interleaved, so a burst of load does not land on one figure only
        for kind in PINGPONGS:
            rates[kind].append(pingpong(kind, args.round_trips, sizes))
        summaries.append(hil_run(args.duration, args.timeout))
    med = {kind: figure(kind, v, "round trips/s") for kind, v in rates.items()}
    med["hil"] = figure("auv-hil", [s["steps_per_s"] for s in summaries], "steps/s")
    print_link(summaries)
    print(f"ratios: auv-hil / pymavlink {med['hil'] / med['pymavlink']:.3f}, "
          f"auv-hil / udp {med['hil'] / med['udp']:.3f}, "
          f"codec / pymavlink {med['codec'] / med['pymavlink']:.3f}")
    if args.profile:
        profile_hil(args.duration, args.timeout)


if __name__ == "__main__":
    main()
