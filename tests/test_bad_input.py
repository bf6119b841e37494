"""Bad input: a one-line error naming the problem, a nonzero exit, no traceback."""

import re
import socket

import pytest

from tests.procs import free_port, one_line_error, run


@pytest.mark.parametrize("module, prog, args, match", [
    ("plant_sim", "auv-sim", ["--connect", "foo"], "unknown connection string 'foo'"),
    ("autopilot", "auv-autopilot", ["--connect", "bogus:127.0.0.1:1"], "unknown connection string"),
    ("autopilot", "auv-autopilot", ["--connect", "udpin:127.0.0.1:99999"], "PORT 0-65535"),
    ("plant_sim", "auv-sim", ["--set", "m=-0.0358", "--check"], "mass m must be positive"),
    ("plant_sim", "auv-sim", ["--set", "N_delta_b=-0.0047", "--check"], "rudder matrix F .*singular"),
    ("plant_sim", "auv-sim", ["--set", "mass=1", "--check"], "unknown coefficient"),
    ("plant_sim", "auv-sim", ["--dt", "0", "--check"], "control period dt"),
    ("plant_sim", "auv-sim", ["--dt=-1e-3", "--check"], "control period dt"),
    ("plant_sim", "auv-sim", ["--dt", "abc"], "--dt: expected a number, got 'abc'"),
    ("plant_sim", "auv-sim", ["--rudder-limit", "-0.4", "--check"], "rudder limit"),
    ("autopilot", "auv-autopilot", ["--dt", "0"], "--dt must be positive"),
    ("autopilot", "auv-autopilot", ["--lambda1", "-5"], "lambda1 must be a positive"),
    ("autopilot.launch.hil", "auv-hil", ["--dt", "0"], "(--dt|control period dt) must be a? ?positive"),
    ("autopilot.launch.hil", "auv-hil", ["--set-nothing"], "unrecognized arguments"),
    ("autopilot.launch.hil", "auv-hil", ["--drift", "-5"], "drift delta"),
    ("autopilot", "auv-autopilot",
     ["--controller", "adaptive", "--filter-form", "edot+phi*e", "--phi", "100"],
     r"Y = e' \+ phi e with phi = 100.0 1/s is not strictly positive real"),
    ("autopilot", "auv-autopilot", ["--controller", "adaptive", "--gamma", "-1"], "gamma"),
    ("autopilot", "auv-autopilot", ["--config", "/nonexistent/c.json"], "cannot read config"),
    ("autopilot.launch.hil", "auv-hil", ["--controller", "fuzzy", "--phi", "0"],
     r"phi\[0\] must be a positive"),
])
@pytest.mark.slow
def test_refused_with_one_line(module, prog, args, match):
    proc = run(module, *args, timeout=60)
    assert proc.returncode != 0
    line = one_line_error(proc.stderr, prog)
    assert re.search(match, line), line


@pytest.mark.slow
def test_port_in_use():
    port = free_port()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as holder:
        holder.bind(("127.0.0.1", port))
        proc = run("autopilot", "--connect", f"udpin:127.0.0.1:{port}", "--wait-timeout", "1", timeout=60)
    assert proc.returncode != 0
    assert f"UDP port {port} is already in use" in one_line_error(proc.stderr, "auv-autopilot")


@pytest.mark.slow
def test_no_vehicle_is_a_clear_timeout(tmp_path):
    port = free_port()
    proc = run("autopilot", "--connect", f"udpin:127.0.0.1:{port}", "--wait-timeout", "0.5",
               "--run-dir", str(tmp_path), timeout=60)
    assert proc.returncode == 3
    assert "no vehicle heartbeat" in one_line_error(proc.stderr, "auv-autopilot")


@pytest.mark.slow
@pytest.mark.parametrize("content, match", [
    ('{"control": {"controller": "adaptive", "phy": 100}}', r"unknown key\(s\) phy in control"),
    ('{"control": {"controller": "pid"}}', "unknown controller 'pid'"),
    ('{"control": {"rule_base": "fancy"}}', "unknown rule base 'fancy'"),
    ('{"control": {"phi": "big"}}', r"control.phi must be float, got 'big'"),
    ('{"controller": "adaptive"}', "unknown section.s. controller in .*; known: control, run"),
    ('[1, 2]', "must hold a table"),
    ('{"phi": ', "cannot read config"),
])
def test_bad_config_file_refused(tmp_path, content, match):
    path = tmp_path / "c.json"
    path.write_text(content)
    proc = run("autopilot", "--config", str(path), timeout=60)
    assert proc.returncode == 2
    assert re.search(match, one_line_error(proc.stderr, "auv-autopilot"))
