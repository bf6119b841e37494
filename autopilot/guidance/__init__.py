"""Where the vehicle should be: reference trajectories with their derivatives."""
