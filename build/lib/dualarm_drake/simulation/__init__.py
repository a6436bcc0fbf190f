"""Layer 6: the whole diagram, guards, and the simulation loop that logs."""
