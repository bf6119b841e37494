"""Benchmark of the throughput issue (10): lockstep auv-hil against the ping-pongs beneath it,
real time at 1 kHz, each controller's step, and where each side's time goes.

    python tests/benchmarks/bench_throughput.py [--runs 5] [--round-trips 5000] [--duration 5]
        [--realtime 60] [--load 2] [--profile] [--only pingpong,hil,realtime,controllers]

Everything is measured in this one invocation, two OS processes over UDP on 127.0.0.1, the
figures interleaved run by run so that a burst of load on this shared machine does not land
on one figure only; each figure is the median (min, max) over --runs.

1. Ping-pongs (round trips/s), a datagram of ODOMETRY's size one way and one of
   SET_ACTUATOR_CONTROL_TARGET's back, each waiting two ways: `sleep` (select() until
   readable) and `poll` (polling for WaitConfig's busy wait, then select(): what the
   project's endpoints do by default):
   - udp:       bare datagrams, no MAVLink (the transport's ceiling on this machine);
   - pymavlink: pack ODOMETRY / SET_ACTUATOR_CONTROL_TARGET with pymavlink, parse with
                parse_buffer; no project code (the floor the issue compares against);
   - codec:     the project's Endpoint and codec (link.wire.endpoint, link.wire.codec) with the lean
                per-step path (link.wire.lean) and, as `codec-pymavlink`, without it;
   - pieces:    one lockstep step of the project's own per-step pieces and nothing else: the
                vehicle side steps the default scenario's Plant and encodes its ODOMETRY, the
                autopilot side decodes it (PymavlinkCodec, lean path), runs AutopilotCore and
                encodes the command, which the vehicle decodes and applies. No Endpoint, no
                dispatch, no safety checks, no tlog or recording: what `auv-hil` would run at
                if its two programs' loops cost nothing (`hil / pieces/poll` is their share).
2. auv-hil lockstep, the default scenario with recording and tlog (`hil`), and beside it
   the same with `--busy-wait 0` (sleeping waits), `--signing` (the cost of signing) and
   `--no-recording`. Each gives the control phase's steps/s (1 / the mean wall time between
   states, from summary.json: start-up and arming excluded) and the whole command's.
3. Real time (--realtime S > 0): `auv-hil --mode realtime` for S s at dt = 1 ms, quiet and
   then beside --load CPU-bound processes (as root, both also with `--rt-priority`): the
   vehicle's step-start lateness (jitter), state-to-command latency and missed steps
   (plant_sim.firmware.timing), and the CPU the two processes used per wall second (what busy waiting
   costs). Beside each, the same conditions for a bare loop (`floor`): two Python processes,
   one sending a datagram at each 1 ms deadline (asleep until the busy wait before it, then
   polling, as the vehicle does), the other answering at once; a step is missed when the
   answer has not come by the next deadline. It has no work at all, so what it misses is the
   machine's (the host's scheduling), not the project's.
4. Controllers: each law's step as the autopilot pays it (tests/benchmarks/bench_controllers.py).
5. --profile: one auv-hil run with each child under cProfile, each side's top functions
   (cProfile inflates Python calls; tests/benchmarks/phases.py times each side's phases
   without it).

Ratios are of medians measured in this run; absolute figures drift with the machine.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import pstats
import resource
import select
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # run as a script from anywhere

from pymavlink.dialects.v20 import common as mavlink2

import link  # noqa: F401  (MAVLINK20 before pymavlink)
from link.wire import messages as m
from link.wire.codec import PymavlinkCodec
from link.wire.endpoint import Endpoint, WaitConfig

HOST = "127.0.0.1"
BUSY_S = WaitConfig().busy_wait_s  # the endpoints' default busy wait
REPLY_TIMEOUT_S = 1.0  # one round trip; longer is a failure
SERVER_IDLE_S = 3.0  # a server ends after this long without a datagram
SERVER_READY_S = 30.0  # wall s for a server to start and say its port
CONTROLS = (0.1, -0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
COV_UNKNOWN = [math.nan] + [0.0] * 20  # as link.wire.codec sends it (trailing zeros truncated)
WAITS = {"sleep": 0.0, "poll": BUSY_S}
PINGPONGS = ("udp/sleep", "udp/poll", "pymavlink/sleep", "pymavlink/poll",
             "codec-pymavlink/poll", "codec/poll", "pieces/poll")
HIL_VARIANTS: dict[str, list[str]] = {
    "hil": [], "hil --busy-wait 0": ["--busy-wait", "0"], "hil --signing": ["--signing"],
    "hil --no-recording": ["--no-recording"],
}
BURNER = "while True: pass"
RT_PRIORITY = 10  # SCHED_FIFO priority of both sides in the --rt-priority real-time runs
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


def odometry(i: int) -> m.Odometry:
    return m.Odometry(i * 1e-3, 1.0 + i * 1e-4, 0.5, 5.0, 0.1, 1.5, 0.01, 0.0, 0.02)


def wire_sizes() -> tuple[int, int]:
    """Bytes of one ODOMETRY and one SET_ACTUATOR_CONTROL_TARGET as the project sends them."""
    codec = PymavlinkCodec(1, 1)
    return len(codec.encode(odometry(1))), len(codec.encode(m.ActuatorTarget(1e-3, CONTROLS, 1, 1, 1000)))


# ---- waiting, as the endpoints do ------------------------------------------------------------------

def await_datagram(s: socket.socket, timeout: float, busy: float) -> bytes | None:
    """The next datagram on `s`: polled for `busy` s, then select() for the rest of `timeout`."""
    if busy > 0:
        end = time.perf_counter() + busy
        while time.perf_counter() < end:
            if select.select([s], [], [], 0)[0]:
                return s.recv(65535)
    if not select.select([s], [], [], timeout)[0]:
        return None
    return s.recv(65535)


# ---- servers (child processes: this script with --serve) ------------------------------------------

def serve(kind: str, busy: float) -> None:
    """Bind an ephemeral port, say it on stdout, answer until SERVER_IDLE_S of quiet."""
    if kind == "codec" or kind == "codec-pymavlink":
        _serve_codec(kind == "codec", busy)
        return
    answer = {"udp": _udp_answer, "pymavlink": _pymavlink_answer, "pieces": _pieces_answer}[kind]()
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((HOST, 0))
    print(f"port {s.getsockname()[1]}", flush=True)  # ready: the first reply is not held up by imports
    while True:
        got = s.recvfrom(65535) if select.select([s], [], [], SERVER_IDLE_S)[0] else None
        if got is None:
            return
        s.connect(got[1])  # one client: from now on a connected socket, as the endpoints use
        break
    data: bytes | None = got[0]
    while data is not None:
        reply = answer(data)
        if reply is not None:
            s.send(reply)
        data = await_datagram(s, SERVER_IDLE_S, busy)


def _udp_answer() -> Callable[[bytes], bytes | None]:
    reply = b"\0" * wire_sizes()[1]
    return lambda _data: reply


def _pymavlink_answer() -> Callable[[bytes], bytes | None]:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=191)

    def answer(data: bytes) -> bytes | None:
        od = next((x for x in mav.parse_buffer(data) or [] if x.get_type() == "ODOMETRY"), None)
        if od is None:
            return None
        out = mav.set_actuator_control_target_encode(od.time_usec, 0, 1, 1, list(CONTROLS)).pack(mav)
        mav.seq = (mav.seq + 1) & 0xFF
        return out

    return answer


def _pieces_answer() -> Callable[[bytes], bytes | None]:
    """The autopilot's per-step pieces (CoSimulation.answer): decode ODOMETRY, measure, the law,
    encode the command."""
    from autopilot.study.cosim import CoSimulation, tables_for

    return CoSimulation(tables_for()).answer


def _serve_codec(lean: bool, busy: float) -> None:
    with Endpoint(f"udpin:{HOST}:0", 1, 191, wait=WaitConfig(busy * 1e6)) as ep:
        ep.codec = PymavlinkCodec(1, 191, lean=lean)
        print(f"port {ep.raw.local_address[1]}", flush=True)
        while got := ep.receive(SERVER_IDLE_S):
            for r in got:
                if isinstance(r.msg, m.Odometry):
                    ep.send(m.ActuatorTarget(r.msg.time_s, CONTROLS, r.system, r.component, r.time_usec))


def start_server(kind: str, busy: float) -> tuple[subprocess.Popen, int]:
    proc = subprocess.Popen([sys.executable, __file__, "--serve", kind, "--busy", repr(busy)],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    if not select.select([proc.stdout], [], [], SERVER_READY_S)[0]:
        proc.kill()
        raise RuntimeError(f"{kind} server said no port within {SERVER_READY_S:g} s")
    line = proc.stdout.readline().split()
    if len(line) != 2 or line[0] != "port":
        proc.kill()
        raise RuntimeError(f"{kind} server exited with {proc.wait()} before saying its port")
    return proc, int(line[1])


# ---- clients (this process) -------------------------------------------------------------------------

Client = Callable[[int], float]  # round trips -> seconds they took


def socket_client(port: int, busy: float, request: Callable[[int], bytes],
                  check: Callable[[bytes], bool]) -> Client:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.connect((HOST, port))

    def run(n: int) -> float:
        t0 = time.perf_counter()
        for i in range(n):
            s.send(request(i))
            reply = await_datagram(s, REPLY_TIMEOUT_S, busy)
            if reply is None or not check(reply):
                raise RuntimeError(f"no reply or a wrong one at round trip {i}")
        return time.perf_counter() - t0

    run.close = s.close  # type: ignore[attr-defined]
    return run


def pymavlink_client(port: int, busy: float) -> Client:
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

    return socket_client(port, busy, request, check)


def codec_client(port: int, busy: float, lean: bool) -> Client:
    ep = Endpoint(f"udpout:{HOST}:{port}", 1, 1, wait=WaitConfig(busy * 1e6))
    ep.codec = PymavlinkCodec(1, 1, lean=lean)

    def run(n: int) -> float:
        t0 = time.perf_counter()
        for i in range(n):
            ep.send(odometry(i))
            if not any(isinstance(r.msg, m.ActuatorTarget) for r in ep.receive(REPLY_TIMEOUT_S)):
                raise RuntimeError(f"no reply at round trip {i}")
        return time.perf_counter() - t0

    run.close = ep.close  # type: ignore[attr-defined]
    return run


def pieces_client(port: int, busy: float) -> Client:
    """The vehicle's per-step pieces (CoSimulation.publish and apply): its state's ODOMETRY out;
    the command in, applied, a step."""
    from autopilot.study.cosim import CoSimulation, tables_for

    sim = CoSimulation(tables_for())

    def check(reply: bytes) -> bool:
        sim.apply(reply)  # raises on anything but a command
        return True

    return socket_client(port, busy, lambda _i: sim.publish(), check)


def make_client(kind: str, port: int, busy: float) -> Client:
    if kind == "pieces":
        return pieces_client(port, busy)
    if kind == "udp":
        payload = b"\0" * wire_sizes()[0]
        return socket_client(port, busy, lambda _i: payload, lambda _r: True)
    if kind == "pymavlink":
        return pymavlink_client(port, busy)
    return codec_client(port, busy, lean=kind == "codec")


def pingpong(name: str, n: int) -> float:
    """Round trips/s of one ping-pong `kind/wait`: a warm-up of n/10, then n timed."""
    kind, wait = name.split("/")
    busy = WAITS[wait]
    proc, port = start_server(kind, busy)
    client = make_client(kind, port, busy)
    try:
        client(max(n // 10, 1))  # untimed: caches, branch predictors, the scheduler
        return n / client(n)
    finally:
        client.close()  # type: ignore[attr-defined]
        try:
            proc.wait(timeout=SERVER_IDLE_S + 5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


# ---- auv-hil ------------------------------------------------------------------------------------------

def hil_command(run_dir: str, duration: float, extra: list[str], timeout: float) -> list[str]:
    return [sys.executable, "-m", "autopilot.launch.hil", "--duration", repr(duration), "--run-dir", run_dir,
            "--timeout", repr(timeout), *extra]


def hil_run(duration: float, extra: list[str], timeout: float, cwd: Path | None = None,
            env: dict[str, str] | None = None) -> dict[str, Any]:
    """One auv-hil run (from the tree at `cwd`, in `env`; both by default this process's):
    summary.json, the vehicle's summary, the command's wall s and CPU s."""
    with tempfile.TemporaryDirectory() as d:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run(hil_command(d, duration, extra, timeout), stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True, timeout=timeout + 30, check=False,
                              cwd=cwd, env=env)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if proc.returncode != 0:
            raise RuntimeError(f"auv-hil {' '.join(extra)} exited with {proc.returncode}: "
                               f"{proc.stderr.strip()[-400:]}")
        out = json.loads((Path(d) / "summary.json").read_text())
        out["vehicle"] = json.loads((Path(d) / "vehicle_summary.json").read_text())
        out["command_wall_s"] = wall
        out["cpu_s"] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        return out


def control_rate(s: dict[str, Any]) -> float:
    return float(s["link"]["control_steps_per_s"])


def whole_rate(s: dict[str, Any]) -> float:
    return s["steps"] / s["command_wall_s"]


# ---- real time ------------------------------------------------------------------------------------------

@contextlib.contextmanager
def burners(n: int):
    procs = [subprocess.Popen([sys.executable, "-c", BURNER]) for _ in range(n)]
    try:
        yield
    finally:
        for p in procs:
            p.kill()
            p.wait()


def realtime(seconds: float, load: int, timeout: float) -> None:
    print(f"\nreal time: auv-hil --mode realtime, {seconds:g} s at dt = 1 ms (1 kHz), busy wait "
          f"{BUSY_S * 1e6:g} us")
    cases = [("quiet", 0, []), (f"beside {load} CPU-bound processes", load, [])]
    if os.geteuid() == 0:  # SCHED_FIFO needs CAP_SYS_NICE
        cases += [(f"beside {load}, --rt-priority {RT_PRIORITY}", load, ["--rt-priority", str(RT_PRIORITY)]),
                  (f"quiet, --rt-priority {RT_PRIORITY}", 0, ["--rt-priority", str(RT_PRIORITY)])]
    for label, n, extra in cases:
        if n > 0 and load <= 0:
            continue
        with burners(n):
            s = hil_run(seconds, ["--mode", "realtime", *extra], timeout)
            floor = rt_floor_run(seconds, int(extra[1]) if extra else 0)
        t = s["vehicle"]["timing"]
        late, lat = t.get("lateness", {}), t.get("latency", {})
        print(f"  {label}: steps {s['vehicle']['steps']}, missed {t.get('missed_steps')}, "
              f"step-start lateness p50 {late.get('p50_us')} p99 {late.get('p99_us')} "
              f"max {late.get('max_us')} us; state-to-command latency p50 {lat.get('p50_us')} "
              f"p99 {lat.get('p99_us')} max {lat.get('max_us')} us; "
              f"CPU {s['cpu_s'] / s['command_wall_s']:.2f} s per wall s (both processes and the launcher); "
              f"RMS e_y {s['e_y']['all']['rms']:.3g} m")
        print(f"    floor, the same conditions: missed {floor['missed']} of {floor['steps']}, "
              f"lateness p50 {floor['p50_us']:.0f} p99 {floor['p99_us']:.0f} max {floor['max_us']:.0f} us")


def rt_floor_run(seconds: float, priority: int) -> dict[str, Any]:
    """The bare real-time loop (see the module's doc) in a child process: its figures."""
    cmd = [sys.executable, __file__, "--rt-floor", repr(seconds), "--rt-floor-priority", str(priority)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds + 60, check=True)
    return json.loads(out.stdout.splitlines()[-1])


def rt_floor(seconds: float, priority: int) -> None:
    """A sender stepping at 1 kHz as the vehicle waits for its deadlines, and an echo child; the
    figures as one JSON line. Both under SCHED_FIFO `priority` when it is not 0."""
    if priority:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))  # the child inherits it
    period, steps = 1e-3, round(seconds / 1e-3)
    sender, echo = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    for s in (sender, echo):
        s.bind((HOST, 0))
    sender.connect(echo.getsockname())
    echo.connect(sender.getsockname())
    child = os.fork()
    if child == 0:
        with contextlib.suppress(BaseException):
            while (data := await_datagram(echo, SERVER_IDLE_S, BUSY_S)) is not None:
                echo.send(data[:55])
        os._exit(0)
    payload, late, missed, answered = bytes(242), [], 0, True
    start = time.perf_counter()
    for k in range(steps):
        due = start + (k + 1) * period
        while (now := time.perf_counter()) < due:
            left = due - now
            readable = select.select([sender], [], [], max(left - BUSY_S, 0.0) if left > BUSY_S else 0)[0]
            if readable:
                sender.recv(65535)
                answered = True
        late.append(now - due)
        missed += not answered
        answered = False
        sender.send(payload)
    sender.close()
    os.waitpid(child, 0)
    late.sort()
    print(json.dumps({"steps": steps, "missed": missed, "p50_us": late[steps // 2] * 1e6,
                      "p99_us": late[int(steps * 0.99)] * 1e6, "max_us": late[-1] * 1e6}))


# ---- profile --------------------------------------------------------------------------------------------

def _profiled(cmd: list[str], out: Path) -> list[str]:
    """[python, -m, mod, *rest] -> the same under cProfile, writing `out`."""
    assert cmd[1] == "-m", cmd
    return [cmd[0], "-c", WRAPPER, cmd[2], str(out), *cmd[3:]]


def profile_hil(duration: float, timeout: float) -> None:
    from autopilot.launch import hil
    from link.wire.transport import free_port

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
        print(f"\nprofile: one auv-hil run under cProfile (which inflates Python calls), exit codes {codes}, "
              f"{control_rate(summary):,.0f} steps/s in the control phase (profiled)")
        for side, path in outs.items():
            _print_top(side, path)


def _print_top(side: str, path: Path, top: int = 20) -> None:
    if not path.exists():
        print(f"\n{side}: no profile written")
        return
    buf = io.StringIO()
    pstats.Stats(str(path), stream=buf).strip_dirs().sort_stats("tottime").print_stats(top)
    lines = buf.getvalue().splitlines()
    start = next((i for i, line in enumerate(lines) if "ncalls" in line), 0)
    print(f"\n{side}: top {top} by own time")
    print("\n".join(line for line in lines[start:] if line.strip()))


# ---- report -------------------------------------------------------------------------------------------

def figure(name: str, values: list[float], unit: str) -> float:
    med = statistics.median(values)
    print(f"{name:22s} {med:10,.0f} {unit}  "
          f"(min {min(values):,.0f}, max {max(values):,.0f}, n={len(values)})")
    return med


def print_hil_detail(name: str, runs: list[dict[str, Any]]) -> None:
    for i, s in enumerate(runs):
        t = s["vehicle"]["timing"]
        lat, work = t["latency"], t.get("work", {})
        print(f"    {name} run {i + 1}: steps {s['steps']}, whole command {whole_rate(s):,.0f} steps/s, "
              f"autopilot turnaround incl. link p50 {lat.get('p50_us')} us, "
              f"vehicle step p50 {work.get('p50_us')} us, "
              f"lost {s['link']['lost']}, CPU {s['cpu_s'] / s['command_wall_s']:.2f} s/s")


def memory_per_step() -> None:
    from autopilot.control.core import TRACE_FIELDS
    from plant_sim.firmware.publisher import Trace

    print(f"\nmemory per step (float64 arrays): vehicle trace {8 * len(Trace.FIELDS)} B, "
          "vehicle timing 16 B, "
          f"autopilot trace {8 * len(TRACE_FIELDS)} B, autopilot step intervals 8 B; the recording's buffers "
          "are sent in batches and do not grow with the run")


def run_controllers() -> None:
    path = Path(__file__).with_name("bench_controllers.py")
    if not path.exists():
        print("\ncontrollers: bench_controllers.py not found")
        return
    print("\ncontrollers (tests/benchmarks/bench_controllers.py):", flush=True)
    subprocess.run([sys.executable, str(path)], check=False, timeout=600)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=5, help="runs of each figure (default: 5)")
    ap.add_argument("--round-trips", type=int, default=5000, help="per ping-pong run (default: 5000)")
    ap.add_argument("--duration", type=float, default=20.0,
                    help="auv-hil lockstep model s (default: 20, the paper's run)")
    ap.add_argument("--realtime", type=float, default=0.0,
                    help="real-time run length, wall s (default: 0, none)")
    ap.add_argument("--load", type=int, default=2, help="CPU-bound processes beside the loaded real-time run")
    ap.add_argument("--timeout", type=float, default=300.0, help="wall s per auv-hil run (default: 300)")
    ap.add_argument("--profile", action="store_true", help="also one auv-hil run under cProfile")
    ap.add_argument("--only", default="pingpong,hil,realtime,controllers",
                    help="comma-separated parts to run")
    ap.add_argument("--serve", help=argparse.SUPPRESS)
    ap.add_argument("--busy", type=float, default=0.0, help=argparse.SUPPRESS)
    ap.add_argument("--rt-floor", type=float, default=0.0, help=argparse.SUPPRESS)
    ap.add_argument("--rt-floor-priority", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.rt_floor:
        rt_floor(args.rt_floor, args.rt_floor_priority)
        return
    if args.serve:
        serve(args.serve, args.busy)
        return
    parts = set(args.only.split(","))
    sizes = wire_sizes()
    print(f"datagrams: ODOMETRY {sizes[0]} B, SET_ACTUATOR_CONTROL_TARGET {sizes[1]} B; "
          f"{args.runs} runs each; ping-pongs {args.round_trips} round trips; "
          f"auv-hil {args.duration:g} s of model time at dt = 1 ms; "
          f"poll = busy wait {BUSY_S * 1e6:g} us, then select()")
    rates: dict[str, list[float]] = {k: [] for k in PINGPONGS} if "pingpong" in parts else {}
    hils: dict[str, list[dict[str, Any]]] = {k: [] for k in HIL_VARIANTS} if "hil" in parts else {}
    for _ in range(args.runs):
        for kind in rates:
            rates[kind].append(pingpong(kind, args.round_trips))
        for name, extra in HIL_VARIANTS.items() if hils else ():
            hils[name].append(hil_run(args.duration, extra, args.timeout))
    report(rates, hils)
    if "realtime" in parts and args.realtime > 0:
        realtime(args.realtime, args.load, args.timeout)
    if "controllers" in parts:
        run_controllers()
    memory_per_step()
    if args.profile:
        profile_hil(args.duration, args.timeout)


def report(rates: dict[str, list[float]], hils: dict[str, list[dict[str, Any]]]) -> None:
    med = {kind: figure(kind, v, "round trips/s") for kind, v in rates.items()}
    for name, runs in hils.items():
        med[name] = figure(name, [control_rate(s) for s in runs], "steps/s (control phase)")
    for name, runs in hils.items():
        print_hil_detail(name, runs)
    pairs = [("hil", "pymavlink/poll"), ("hil", "pymavlink/sleep"), ("hil", "udp/poll"), ("hil", "udp/sleep"),
             ("hil", "pieces/poll"), ("pieces/poll", "pymavlink/poll"),
             ("codec/poll", "pymavlink/poll"), ("codec/poll", "codec-pymavlink/poll"),
             ("hil --signing", "hil"), ("hil --busy-wait 0", "hil"), ("hil --no-recording", "hil")]
    shown = [f"{a} / {b} {med[a] / med[b]:.3f}" for a, b in pairs if a in med and b in med and med[b] > 0]
    if shown:
        print("ratios of medians: " + "; ".join(shown))


if __name__ == "__main__":
    main()
