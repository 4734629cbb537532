"""Warp kernels of warpquad: the controller, the task kernels and the masked resets."""
