"""Layer 7: metrics, stability (eq. 37) and grasp scores from the logs."""
