"""The autopilot process on the wire: discovery, arming, the control loop, preflight, actuator
profiles, watches."""
