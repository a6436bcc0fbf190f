"""Layer 5: the paper's blocks, one LeafSystem each, their compiled kernels, the controller."""
