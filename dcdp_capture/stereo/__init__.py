"""AI stereo disparity for the ground truth: network, training data, training, inference, SGBM.

Heavy imports (torch) live in the modules, not here, so importing the package stays cheap.
Disparity convention (docs/design.md): float32 pixels, positive, left image is the reference,
x_right = x_left - d.
"""
