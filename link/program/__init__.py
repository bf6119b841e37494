"""What every program shares: clocks, process conventions (one-line errors, exit codes, signals),
output files."""
