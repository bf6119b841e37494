"""The vehicle description both sides read: hydrodynamic coefficients, rudders, scale, scenarios,
the vehicle files."""
