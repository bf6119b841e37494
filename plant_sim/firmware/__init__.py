"""The emulated autopilot firmware on the wire: commands, modes, flavors, parameters, failsafes,
what it publishes."""
