"""One way to start a vehicle/autopilot pair as two OS processes, and to always reap both.

    def test_x(pair):                      # the fixture (tests/conftest.py)
        p = pair(["--mode", "realtime"], ["--hold-timeout", "0.2"], duration=3.0)
        p.ap_err.wait_for("run time", timeout=30)
        p.wait_ok()
        p.summary()["steps"]

Layout: the autopilot listens (udpin) on a free loopback port and the vehicle sends to it,
as PX4 SITL's offboard link; `vehicle_listens=True` swaps them (a vehicle offering a port to
several controllers). Each side writes its tlog; the vehicle its trace and summary. A
lockstep vehicle stops at `duration`; a real-time one runs until the autopilot disarms it.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tests.procs import REPO, LineWatcher, free_port, reap, start


@dataclass
class Pair:
    dir: Path
    port: int
    ap: subprocess.Popen
    sim: subprocess.Popen
    ap_err: LineWatcher
    sim_err: LineWatcher

    @property
    def ap_dir(self) -> Path:
        return self.dir / "ap"

    def wait(self, timeout: float = 60.0) -> tuple[int, int]:
        return self.ap.wait(timeout=timeout), self.sim.wait(timeout=timeout)

    def wait_ok(self, timeout: float = 60.0) -> None:
        assert self.ap.wait(timeout=timeout) == 0, self.ap_err.rest()
        assert self.sim.wait(timeout=timeout) == 0, self.sim_err.rest()

    def summary(self) -> dict[str, Any]:
        return json.loads((self.ap_dir / "summary.json").read_text())

    def autopilot_ends(self, since: float, timeout: float = 30.0) -> tuple[int, float, str]:
        """The autopilot's exit code, the seconds from `since` (time.monotonic) to its exit and
        its stderr; then the vehicle, left running, is stopped."""
        code = self.ap.wait(timeout=timeout)
        after = time.monotonic() - since
        err = self.ap_err.rest()
        self.sim.terminate()
        self.sim.wait(timeout=timeout)
        return code, after, err

    def vehicle_summary(self) -> dict[str, Any]:
        return json.loads((self.dir / "vehicle.json").read_text())

    def vehicle_trace(self) -> dict[str, np.ndarray]:
        with np.load(self.dir / "vehicle_trace.npz") as tr:
            return {k: tr[k] for k in tr.files}

    def autopilot_trace(self) -> dict[str, np.ndarray]:
        with np.load(self.ap_dir / "autopilot_trace.npz") as tr:
            return {k: tr[k] for k in tr.files}

    def vehicle_port(self) -> int:
        """The vehicle's own UDP port, from its first log line."""
        line = self.sim_err.wait_for("vehicle ", timeout=30)
        return int(re.search(r"local [\d.]+:(\d+)\)", line).group(1))


class PairStarter:
    """The fixture's callable: starts pairs, and reaps every process it started."""

    def __init__(self, tmp_path: Path) -> None:
        self.tmp_path = tmp_path
        self.procs: list[subprocess.Popen] = []

    def __call__(self, sim_args: list[str] | tuple[str, ...] = (), ap_args: list[str] | tuple[str, ...] = (),
                 *, duration: float = 3.0, vehicle_first: bool = False, vehicle_listens: bool = False,
                 name: str = "", vehicle_until: list[str] | None = None) -> Pair:
        d = self.tmp_path / name if name else self.tmp_path
        d.mkdir(parents=True, exist_ok=True)
        port = free_port()
        ap_url, sim_url = (f"udpin:127.0.0.1:{port}", f"udpout:127.0.0.1:{port}")
        if vehicle_listens:
            ap_url, sim_url = f"udpout:127.0.0.1:{port}", f"udpin:127.0.0.1:{port}"
        realtime = "realtime" in sim_args
        until = ["--until-disarmed"] if realtime else ["--duration", str(duration)]
        if vehicle_until is not None:  # how the vehicle's run ends, if not as above ([]: when stopped)
            until = vehicle_until
        ap_cmd = ["--connect", ap_url, "--run-dir", str(d / "ap"), "--duration", str(duration),
                  "--progress", "0.5", "--tlog", str(d / "autopilot.tlog"), *ap_args]
        sim_cmd = ["--connect", sim_url, *until, "--tlog", str(d / "vehicle.tlog"),
                   "--trace", str(d / "vehicle_trace.npz"), "--summary", str(d / "vehicle.json"), *sim_args]
        if vehicle_first or vehicle_listens:
            sim = self._start("plant_sim", sim_cmd)
            sim_err = LineWatcher(sim)
            sim_err.wait_for("vehicle ", timeout=30)  # its port is open before the autopilot starts
            ap = self._start("autopilot", ap_cmd)
            ap_err = LineWatcher(ap)
        else:
            ap = self._start("autopilot", ap_cmd)
            ap_err = LineWatcher(ap)
            sim = self._start("plant_sim", sim_cmd)
            sim_err = LineWatcher(sim)
        return Pair(d, port, ap, sim, ap_err, sim_err)

    def start(self, module: str, *args: str) -> subprocess.Popen:
        """Another process (a second vehicle, say), reaped with the rest."""
        return self._start(module, list(args))

    def _start(self, module: str, args: list[str]) -> subprocess.Popen:
        proc = start(module, *args)
        self.procs.append(proc)
        return proc

    def reap(self) -> None:
        reap(*self.procs)


def intrude(tmp_path: Path, port: int, datagrams: list[bytes], interval: float = 0.002, listen: float = 0.2,
            hello: str | None = None, ports: int = 1) -> dict[str, Any]:
    """A third process (tests/intruder.py) puts `datagrams` on the wire to `port`, from `ports`
    sockets of its own in turn; its report."""
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps({"target": ["127.0.0.1", port], "datagrams": [d.hex() for d in datagrams],
                                "interval": interval, "listen": listen, "hello": hello, "ports": ports}))
    proc = subprocess.run([sys.executable, "-m", "tests.intruder", str(plan)], capture_output=True, text=True,
                          timeout=60, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def applied_only_from(vehicle_alpha: np.ndarray, commanded: np.ndarray, full_scale: float = 1000.0) -> bool:
    """Every rudder angle the vehicle applied is neutral or one the controller commanded
    (to the wire's float32 resolution): nothing a third party sent was ever applied."""
    cmds = np.sort(np.append(commanded, 0.0))
    i = np.clip(np.searchsorted(cmds, vehicle_alpha), 1, len(cmds) - 1)
    nearest = np.minimum(np.abs(vehicle_alpha - cmds[i - 1]), np.abs(vehicle_alpha - cmds[i]))
    return bool(np.all(nearest <= 1e-6 * full_scale))


def states_answered(summary: dict[str, Any]) -> int:
    """States of the run either controlled or overtaken in the same poll (a backlog skipped):
    on loopback, where nothing is lost, every state the vehicle published in the run."""
    return summary["steps"] + summary["safety"]["refused"].get("skipped", 0)


def wait_until(condition: Callable[[], bool], timeout: float, poll: float = 0.02) -> None:
    """Until condition() holds (re-checked every `poll` s), at most `timeout` s; else fail."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"condition not met within {timeout} s")
        time.sleep(poll)
