"""The simulated vehicle: horizontal-plane AUV dynamics, eqs (3)-(11), and the process that
speaks MAVLink 2 as the vehicle would."""
