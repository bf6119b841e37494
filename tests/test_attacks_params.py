"""Issue 21, holes 1 and 3, as an attacker on the network does them: a third OS process
(tests/intruder.py) sends pymavlink frames to a running vehicle, in every flavor, while its
controller flies it.

- 1: commands whose parameters are NaN or +/-inf (one SET_MESSAGE_INTERVAL with param1 = inf
  killed the vehicle with a traceback): each is answered, none kills it, the run completes;
- 3: PARAM_SET of the controller's id, the rudder limit and the rudder rate from a stranger:
  no reply, counted, nothing changed, the run completes with its own controller.

The in-process sweep over every command, parameter and value is tests/test_command_params.py.
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from plant_sim.firmware.flavor import FLAVORS
from tests.harness import intrude, states_answered

RUDDERS = ["--rudders", "realistic"]  # a servo's PWM step is then fine enough for every profile
RT = ["--mode", "realtime", "--dt", "0.01", *RUDDERS]
AP = ["--dt", "0.01", "--transient", "2", *RUDDERS, "--reference", "flyable"]
PROFILE = {"generic": "target", "px4": "do-set-actuator", "ardupilot": "do-set-servo"}
STRANGER, GCS = (77, 1), (255, 190)
SET_MESSAGE_INTERVAL, REQUEST_MESSAGE, DO_SET_MODE = 511, 512, 176
REAL32 = 9  # MAV_PARAM_TYPE_REAL32


def _hostile_commands() -> list[bytes]:
    """Every parameter of three commands NaN, +inf, -inf in turn, from a stranger; and of the
    two read-only ones from the ground station's ids."""
    frames = []
    for ids, commands in ((STRANGER, (SET_MESSAGE_INTERVAL, REQUEST_MESSAGE, DO_SET_MODE)),
                          (GCS, (SET_MESSAGE_INTERVAL, REQUEST_MESSAGE))):
        mav = mavlink2.MAVLink(None, *ids)
        for command in commands:
            for index in range(7):
                for value in (math.nan, math.inf, -math.inf):
                    params = [0.0] * 7
                    params[index] = value
                    frames.append(mavlink2.MAVLink_command_long_message(1, 1, command, 0, *params).pack(mav))
    return frames


def _stranger_param_sets(flavor: str) -> list[bytes]:
    names = FLAVORS[flavor].names
    mav = mavlink2.MAVLink(None, *STRANGER)
    writes = (("controller_system", 77.0), ("rudder_limit", 1e-3), ("rudder_rate", 1e-3))
    return [mavlink2.MAVLink_param_set_message(1, 1, names[key].encode(), value, REAL32).pack(mav)
            for key, value in writes]


@pytest.mark.slow
@pytest.mark.parametrize("flavor", sorted(FLAVORS))
def test_hostile_parameters_and_a_stranger_s_parameter_writes_change_nothing(tmp_path, pair, flavor):
    p = pair([*RT, "--flavor", flavor], [*AP, "--actuator", PROFILE[flavor]], duration=4.0,
             vehicle_listens=True, vehicle_until=["--until-disarmed"])
    p.ap_err.wait_for("run time", timeout=30)
    commands, param_sets = _hostile_commands(), _stranger_param_sets(flavor)
    report = intrude(tmp_path, p.port, commands + param_sets, interval=0.002, listen=0.3)
    codes = p.wait()
    vehicle, s = p.vehicle_summary(), p.summary()
    ours = [(c, r) for c, r, target in report["acks_to"] if target in (STRANGER[0], GCS[0])]
    answered = len(ours)  # (a udpin vehicle answers on the link: the controller's acks come too)
    refused = vehicle["refused"]
    print(f"\n{flavor}: sent {report['sent']} ({len(commands)} hostile commands, {len(param_sets)} "
          f"stranger PARAM_SET); acks {answered}, PARAM_VALUE replies "
          f"{report['received'].get('PARAM_VALUE', 0)}, "
          f"param writes refused {refused.get('param_not_authorised', 0)}; exit codes {codes}; "
          f"states answered {states_answered(s)} of 400")
    assert report["sent"] == len(commands) + len(param_sets)
    assert codes == (0, 0), p.ap_err.rest() + p.sim_err.rest()  # no crash, the run completed
    assert answered == len(commands)  # every command answered (DENIED, FAILED or UNSUPPORTED)
    # ACCEPTED only where the hostile value sat in a parameter the command does not use (a
    # request for message 0, HEARTBEAT, on the intruder's own link); never a mode change
    accepted = {command for command, result in ours if result == 0}
    assert accepted <= {SET_MESSAGE_INTERVAL, REQUEST_MESSAGE}
    assert refused["param_not_authorised"] == len(param_sets)
    assert "PARAM_VALUE" not in report["received"]  # no reply to a stranger's write
    assert states_answered(s) == 400 and s["e_y"]["steady"]["rms"] < 4e-3, s  # its own controller flew it
    assert vehicle["accepted"]["commands"] >= 2  # the controller's own arm and disarm
