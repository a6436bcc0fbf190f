"""Layer 0: what every layer uses: output files, exit codes, signals, package data."""
