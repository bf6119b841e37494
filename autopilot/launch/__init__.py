"""Launchers: the commands that start or join both sides (auv-hil, auv-compare) and the
in-process co-simulation they, the tests and the benchmarks share (cosim).

Only these modules may see the simulator, through its public modules (plant_sim.config,
plant_sim.model.plant, plant_sim.firmware.vehicle); the autopilot's own modules never do.
"""
