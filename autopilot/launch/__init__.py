"""Launchers: auv-hil, which starts the simulated vehicle and the autopilot as two processes.

Only this package and the study's co-simulation and batched runs may see the simulator, through
its public modules (plant_sim.config, plant_sim.firmware.vehicle); the autopilot's own modules
never do (tests/test_architecture.py).
"""
