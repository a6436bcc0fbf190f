"""Layer 1: robot facts: the iiwa14's parameters, kinematics, start poses, IK."""
