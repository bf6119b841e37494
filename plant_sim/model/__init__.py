"""The vehicle's physics: dynamics f(t, x, u, p), RK4, rudder actuators, current, drift, the plant
stepped per period."""
