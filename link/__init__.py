"""The contract both sides of the wire share: MAVLink 2 transport, typed messages in SI
units, telemetry logs, and the vehicle model's coefficient type.

`plant_sim` (the vehicle) and `autopilot` (the controller) both import `link`; neither
imports the other. The coefficient type lives here because both sides need it: the
simulator holds the *true* coefficients, the controller a *nominal* set it is configured
with, and they are two instances of this one type.
"""

import os

# pymavlink picks its wire protocol at import time from this variable and falls back to
# MAVLink 1 without it; set it before anything imports pymavlink.
os.environ.setdefault("MAVLINK20", "1")
