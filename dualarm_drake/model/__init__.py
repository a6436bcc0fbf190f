"""Layer 3: the controller's model: dynamics, grasp map, path, feasibility."""
