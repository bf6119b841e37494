"""Bad files and values (issue 21, hole 9): each refused in one line with a nonzero exit,
nothing overwritten or lost.

- Inputs (a config, a tlog to replay): a FIFO, a symlink to /dev/zero, a document nested 5000
  deep. These used to hang on the FIFO, fail with MemoryError on /dev/zero and RecursionError
  on the nesting. Now they are refused before a byte is read (link.program.files.read_regular)
  or as soon as the parser recurses.
- Values: dt, the vehicle's scale, the wire's full scale, our own MAVLink ids, the laws'
  gains, each within a stated range (docs/safety.md).
- A law whose output is not finite: the output is never sent, the vehicle is disarmed and the
  run ends with exit 3.
- Outputs: a second run into an existing run directory (or onto an existing file) is refused
  unless --overwrite is given. The earlier run's files are hashed before and after.
- The signing timestamp store never writes a value its own reader refuses (>= 2^48).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import threading
from pathlib import Path

import pytest

from autopilot import cli as autopilot_cli
from autopilot import config as autopilot_config
from autopilot.control.core import AutopilotCore
from autopilot.controllers.feedback_linearization import FeedbackLinearization
from autopilot.guidance.reference import PAPER_REFERENCE
from autopilot.launch import hil
from autopilot.recording.rerun_stream import Telemetry
from autopilot.runtime.actuation import Actuation
from autopilot.runtime.loop import ControlLoop, LoopConfig
from link.config.options import OptionError
from link.description.coefficients import PAPER
from link.description.scenarios import read_table
from link.program.clock import SimClock
from link.program.files import OutputExistsError, check_output
from link.program.process import ControlLostError
from link.wire import messages as m
from link.wire.signing import TIMESTAMP_LIMIT, SigningError, TimestampStore, timestamp_path, write_key
from plant_sim import cli as sim_cli
from tests.procs import one_line_error, run
from tests.recordings import tlog_messages
from tests.test_timing import DT, ScriptedVehicle

DEEP = 5000  # nesting levels: past Python's default recursion limit of 1000


# --- the bad inputs -------------------------------------------------------------------------
def bad_input(tmp_path: Path, kind: str, suffix: str = ".toml") -> tuple[Path, str]:
    """(a path of the given kind, the words its refusal says)."""
    path = tmp_path / f"bad-{kind}{suffix}"
    if kind == "fifo":
        os.mkfifo(path, 0o600)
        return path, "is a FIFO, not a regular file"
    if kind == "zero":
        path.symlink_to("/dev/zero")
        return path, "is a character device, not a regular file"
    if suffix == ".toml":  # an array 5000 deep; JSON the same in an object
        path.write_text("a = " + "[" * DEEP + "]" * DEEP + "\n")
    else:
        path.write_text('{"a": ' + "[" * DEEP + "]" * DEEP + "}")
    return path, "is nested too deeply"


@pytest.mark.parametrize("kind, suffix", [("fifo", ".toml"), ("zero", ".toml"), ("deep", ".toml"),
                                          ("deep", ".json")])
def test_a_config_that_is_no_regular_file_or_too_deep_is_refused_in_process(tmp_path, kind, suffix):
    path, says = bad_input(tmp_path, kind, suffix)
    outcome: list[BaseException | None] = []

    def attempt() -> None:
        try:
            read_table(path)
            outcome.append(None)
        except BaseException as e:  # RecursionError and MemoryError too: the test names what it wanted
            outcome.append(e)

    # On a thread with a deadline: a blocking open of the FIFO would otherwise hang the suite.
    worker = threading.Thread(target=attempt, daemon=True)
    worker.start()
    worker.join(10.0)
    assert outcome, f"read_table({path}) still blocked after 10 s"
    assert isinstance(outcome[0], OptionError) and says in str(outcome[0]), repr(outcome[0])


def test_a_config_nested_within_the_bound_but_deep_in_tables_is_refused(tmp_path):
    path = tmp_path / "tables.toml"  # dotted keys: no parser recursion, a table 40 deep
    path.write_text("plant." + ".".join(["x"] * 40) + " = 1\n")
    with pytest.raises(OptionError, match="nested too deeply"):
        read_table(path)


@pytest.mark.slow
@pytest.mark.parametrize("module, prog, extra", [("plant_sim", "auv-sim", ["--check"]),
                                                 ("autopilot.launch.hil", "auv-hil", [])])
@pytest.mark.parametrize("kind, suffix", [("fifo", ".toml"), ("zero", ".toml"), ("deep", ".toml"),
                                          ("deep", ".json")])
def test_a_bad_config_file_gives_one_line_at_once(tmp_path, module, prog, extra, kind, suffix):
    path, says = bad_input(tmp_path, kind, suffix)
    run_dir = tmp_path / "run"
    # A FIFO used to hang both programs: the timeout is the failure (subprocess.TimeoutExpired).
    proc = run(module, "--config", str(path), "--run-dir" if prog == "auv-hil" else "--system",
               str(run_dir) if prog == "auv-hil" else "1", *extra, timeout=30)
    assert proc.returncode == 2
    assert says in one_line_error(proc.stderr, prog)
    assert not run_dir.exists()  # refused before anything was written


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["fifo", "zero"])
def test_replay_of_a_fifo_or_dev_zero_gives_one_line(tmp_path, kind):
    path, says = bad_input(tmp_path, kind, ".tlog")
    out = tmp_path / "out.rrd"
    proc = run("autopilot.replay", str(path), "--out", str(out), timeout=30)
    assert proc.returncode == 2
    assert says in one_line_error(proc.stderr, "auv-replay")
    assert not out.exists()


# --- values out of range ----------------------------------------------------------------------
CHECK_REFUSED = [
    (["--dt", "1e308"], r"control period dt must be within \[1e-05, 1\] model s"),
    (["--dt", "1e-300"], r"control period dt must be within \[1e-05, 1\] model s"),
    (["--vehicle-length", "1e300"], r"vehicle length must be within \[0.01, 1000\] m"),
    (["--design-speed", "1e300"], r"design speed must be within \[0.01, 100\] m/s"),
    (["--full-scale", "1e300"], "rudder full_scale must be at most 10000 rad"),
    (["--system", "0"], r"argument --system: must be 1-255 \(0 is the broadcast address\)"),
    (["--component", "0"], r"argument --component: must be 1-255"),
    (["--vehicle-length", "0.01", "--design-speed", "100"],
     "at least 1e-05 s .stamps are whole microseconds"),
]


@pytest.mark.slow
@pytest.mark.parametrize("args, says", CHECK_REFUSED)
def test_check_refuses_values_out_of_range(args, says):
    proc = run("plant_sim", *args, "--check", timeout=60)
    assert proc.returncode == 2
    line = one_line_error(proc.stderr, "auv-sim")
    assert re.search(says, line), line


@pytest.mark.parametrize("args, says", [
    # auv-hil names the vehicle's declaration or the autopilot's, whichever it checks first
    (["--dt", "1e308"], r"(--dt|control period dt) must be within \[1e-05, 1\] model s"),
    (["--dt", "1e-300"], r"(--dt|control period dt) must be within \[1e-05, 1\] model s"),
    (["--lambda1", "1e300"], "lambda1 must be at most 10000 1/s"),
    (["--lambda2", "1e300"], "lambda2 must be at most 10000 1/s"),
    (["--controller", "adaptive", "--gamma", "1e300"], "gamma must be at most 1e"),
    (["--controller", "adaptive", "--phi", "1e300"], "phi must be at most 10000 s"),
    (["--nominal-scale", "1e300"], "nominal_scale must be at most 100"),
    (["--vehicle-length", "1e300"], "vehicle length must be within"),
    (["--full-scale", "1e300"], "rudder full_scale must be at most"),
])
def test_the_autopilot_and_the_launcher_refuse_values_out_of_range(args, says):
    ns = autopilot_cli.parser().parse_args(args)
    with pytest.raises(ValueError, match=says):
        autopilot_cli.settings_from(ns)
    with pytest.raises(ValueError, match=says):
        hil.plan(hil.parser().parse_args(args))


def test_the_bounds_let_every_shipped_setting_through():
    """The presets, scenarios and the REMUS 600 file stay inside the ranges (a known answer:
    each builds)."""
    from link.description.scenarios import SCENARIOS
    from plant_sim.config import Settings as VehicleSettings

    remus = read_table(Path(__file__).resolve().parent.parent / "link/description/vehicles/remus600.toml")
    flown = {**remus, "run": {"reference": "flyable"}}  # as docs/vehicle.md runs it (the paper's path
    # asks 140 rad of its +/-0.4 rad rudders: refused before arming, tests/test_capture.py)
    for tables in [s.tables for s in SCENARIOS.values()] + [flown]:
        VehicleSettings.from_tables({k: v for k, v in tables.items() if k in {"plant", "rudders", "scale"}})
        autopilot_config.Settings.from_tables({k: v for k, v in tables.items()
                                               if k in {"control", "run", "rudders", "scale"}})


@pytest.mark.slow
def test_lambda_1e300_is_refused_before_any_run(tmp_path):
    """It used to give non-finite commands (lambda^2 = inf) and still exit 0."""
    run_dir = tmp_path / "run"
    proc = run("autopilot.launch.hil", "--lambda1", "1e300", "--duration", "0.5", "--run-dir", str(run_dir),
               timeout=120)
    assert proc.returncode == 2
    assert "lambda1 must be at most 10000 1/s, got 1e+300" in one_line_error(proc.stderr, "auv-hil")
    assert not run_dir.exists()


class NanAfter:
    """A law that answers NaN from its `k`-th call on (what an overflowing law would say)."""

    name = "nan_after"

    def __init__(self, k: int) -> None:
        self.inner, self.k, self.calls = FeedbackLinearization(PAPER, 5.0), k, 0

    def update(self, meas, ref, dt):
        self.calls += 1
        return (math.nan, 0.0) if self.calls >= self.k else self.inner.update(meas, ref, dt)

    def reset(self) -> None:
        self.inner.reset()

    def terms(self) -> dict[str, float]:
        return {}


def test_a_non_finite_command_is_never_sent_and_ends_the_run():
    """On the simulated clock: the 100th state's answer is NaN. Neutral goes out instead, the
    vehicle is disarmed, and the run ends with ControlLostError (exit 3), not with success."""
    clock = SimClock()
    veh = ScriptedVehicle(clock)
    veh.stream(0.001, 3.0, 0.001)
    core = AutopilotCore(NanAfter(100), PAPER_REFERENCE, DT)
    loop = ControlLoop(LoopConfig(duration=2.0, preflight=False), core, Actuation(), veh.link,
                       Telemetry(None), clock)
    with pytest.raises(ControlLostError, match=r"not finite at run time 0\.099 s"):
        loop.run()
    sent = [tgt.controls[:2] for _, tgt in veh.link.sent_of(m.ActuatorTarget)]
    assert all(math.isfinite(c) for pair in sent for c in pair)
    assert sent[99] == (0.0, 0.0)  # the answer to the NaN: neutral
    assert len(sent) <= 101  # the run ended at once (at most the state already arrived is answered)
    assert loop.refused["controller_nonfinite"] >= 1
    arms = [c.params[0] for _, c in veh.link.sent_of(m.CommandLong) if c.command == 400]
    assert arms == [1.0, 0.0] and not veh.armed


@pytest.mark.slow
def test_a_law_that_overflows_in_a_real_run_is_never_flown_on(tmp_path):
    """Two processes: the controller's model with N_r = 1e308 (finite, in no bound) makes the
    law's output overflow at the first state. The vehicle receives neutral, is disarmed, and
    the run ends with exit 3 and the autopilot's one error line; it used to exit 0."""
    d = tmp_path / "run"
    proc = run("autopilot.launch.hil", "--model-set", "N_r=1e308", "--duration", "0.5", "--no-recording",
               "--run-dir", str(d), timeout=120)
    assert proc.returncode == 3, proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("auv-autopilot: error: ")]
    assert errors == ["auv-autopilot: error: the controller's output was not finite at run time 0.000 s "
                      "(neutral rudders sent instead); ending the run"], proc.stderr
    summary = json.loads((d / "summary.json").read_text())  # written however the run ended
    assert summary["safety"]["refused"]["controller_nonfinite"] == 1 and summary["steps"] == 1
    targets = [x for x in tlog_messages(d / "vehicle.tlog") if x.get_type() == "SET_ACTUATOR_CONTROL_TARGET"]
    assert targets and all(x.controls[:2] == [0.0, 0.0] for x in targets)  # only neutral ever sent
    vehicle = json.loads((d / "vehicle_summary.json").read_text())
    assert vehicle["accepted"]["commands"] == 2 and vehicle["armed"] is False  # armed, then disarmed
    print(f"\noverflowing law: {len(targets)} commands sent, all neutral; exit {proc.returncode}")


# --- outputs never overwritten ---------------------------------------------------------------
def digest(d: Path) -> dict[str, str]:
    return {str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(d.rglob("*")) if p.is_file()}


def test_check_output_refuses_a_non_empty_dir_and_an_existing_file(tmp_path):
    check_output(tmp_path / "new", False)  # nothing there: fine
    check_output(tmp_path, False)  # an empty directory: fine
    (tmp_path / "summary.json").write_text("{}")
    with pytest.raises(OutputExistsError, match="already holds 1 entries; give --overwrite"):
        check_output(tmp_path, False)
    with pytest.raises(OutputExistsError, match="already exists; give --overwrite"):
        check_output(tmp_path / "summary.json", False)
    check_output(tmp_path, True)
    assert (tmp_path / "summary.json").read_text() == "{}"


@pytest.mark.slow
def test_a_second_hil_run_into_a_run_dir_is_refused_without_overwrite(tmp_path):
    d = tmp_path / "run"
    args = ("--duration", "0.3", "--no-recording", "--signing", "--run-dir", str(d))
    first = run("autopilot.launch.hil", *args, timeout=120)
    assert first.returncode == 0, first.stderr
    before = digest(d)
    assert {"summary.json", "vehicle.tlog", "vehicle_trace.npz", "autopilot_trace.npz", "signing.key",
            "vehicle_summary.json"} <= set(before)
    again = run("autopilot.launch.hil", *args, timeout=120)
    assert again.returncode == 2
    assert "give --overwrite" in one_line_error(again.stderr, "auv-hil")
    assert digest(d) == before  # every file of the first run, byte for byte, and no new one
    print(f"\nsecond run refused: {len(before)} files of the first kept byte for byte")
    replaced = run("autopilot.launch.hil", *args, "--overwrite", timeout=120)
    assert replaced.returncode == 0, replaced.stderr
    assert digest(d)["signing.key"] != before["signing.key"]  # a fresh key: the run did replace them


@pytest.mark.slow
def test_the_other_programs_refuse_an_existing_output(tmp_path):
    d = tmp_path / "old"
    d.mkdir()
    (d / "summary.json").write_text('{"steps": 1}\n')
    tlog = tmp_path / "v.tlog"
    tlog.write_bytes(b"old")
    rrd = tmp_path / "v.rrd"
    rrd.write_bytes(b"old")
    before = digest(tmp_path)
    cases = [("autopilot", "auv-autopilot", ["--run-dir", str(d), "--wait-timeout", "0.2"]),
             ("autopilot", "auv-autopilot", ["--run-dir", str(tmp_path / "new"), "--tlog", str(tlog),
                                             "--wait-timeout", "0.2"]),
             ("plant_sim", "auv-sim", ["--tlog", str(tlog), "--check"]),
             ("autopilot.replay", "auv-replay", [str(tlog), "--out", str(rrd)]),
             ("autopilot.study.command", "auv-compare", ["--out", str(d), "--scenarios", "nominal",
                                                         "--cases", "0", "--duration", "0.1"])]
    for module, prog, args in cases:
        proc = run(module, *args, timeout=120)
        assert proc.returncode == 2, (prog, proc.stderr)
        assert "give --overwrite" in one_line_error(proc.stderr, prog)
    assert digest(tmp_path) == before and not (tmp_path / "new").exists()


# --- the signing timestamp store ------------------------------------------------------------
def stored_file(tmp_path: Path, value: int) -> Path:
    key = tmp_path / "k"
    write_key(key)
    path = timestamp_path(key)
    path.write_text(f"{value}\n")
    os.chmod(path, 0o600)
    return key


def test_a_stored_timestamp_without_room_below_2_48_is_refused_at_start(tmp_path):
    key = stored_file(tmp_path, TIMESTAMP_LIMIT - 2)  # the reader takes it: below 2^48
    before = timestamp_path(key).read_bytes()
    with pytest.raises(SigningError, match="less than a year of timestamps below the 48-bit limit"):
        TimestampStore(key)
    assert timestamp_path(key).read_bytes() == before


def test_the_store_never_writes_a_value_its_reader_refuses(tmp_path):
    key = stored_file(tmp_path, 5)
    store = TimestampStore(key)
    with pytest.raises(SigningError, match="past the 48-bit limit"):
        store.save(TIMESTAMP_LIMIT)
    assert TimestampStore(key).read() == 5  # unchanged, and still readable
    assert store.save(TIMESTAMP_LIMIT - 1) == TIMESTAMP_LIMIT - 1  # the largest it holds
    assert store.read() == TIMESTAMP_LIMIT - 1


@pytest.mark.slow
def test_a_vehicle_with_a_timestamp_file_near_2_48_refuses_in_one_line(tmp_path):
    key = stored_file(tmp_path, TIMESTAMP_LIMIT - 1000)
    before = timestamp_path(key).read_bytes()
    proc = run("plant_sim", "--signing-key", str(key), "--connect", "udpout:127.0.0.1:9", "--wait-timeout",
               "0.5", timeout=60)
    assert proc.returncode == 2
    assert "48-bit limit" in one_line_error(proc.stderr, "auv-sim")
    assert timestamp_path(key).read_bytes() == before


@pytest.mark.parametrize("flag, value", [("--system", "256"), ("--system", "0"), ("--component", "0")])
def test_both_parsers_refuse_an_own_id_outside_1_255(capsys, flag, value):
    for parser in (sim_cli.parser(), autopilot_cli.parser()):
        with pytest.raises(SystemExit) as e:
            parser.parse_args([flag, value])
        assert e.value.code == 2
        assert f"argument {flag}: must be 1-255" in one_line_error(capsys.readouterr().err, parser.prog)
