"""Layer 4: the simulated station: plant, cube, welds or pads, sensors, disturbance."""
