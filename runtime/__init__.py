"""What runs on the robot: perception, tracking, planning, control, hardware protocols.

Depends on the strawpick core, numpy, opencv, onnxruntime, filterpy and scipy only; never on
torch or MuJoCo (a test enforces it).
"""
