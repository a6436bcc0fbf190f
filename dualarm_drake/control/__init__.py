"""Layer 5: the paper's blocks, one LeafSystem each, their compiled kernels, the controller."""

CONTROLLER_PATHS = ("auto", "fused", "blocks")
"""How the tracking controller runs each tick (``controller.make_controller``'s ``path``;
``auto``, the default of a run, is ``fused`` wherever ``controller.fused_does_not_apply``
says nothing). Both give the same logs bit for bit (tests/test_fused.py): a choice of speed,
not of results. Here, not in ``controller``, so the command line reads it without Drake."""
