"""The MuJoCo world, scenario generator, synthetic data writer, episode runner and reports.

Importing this package does not import MuJoCo; the modules that need it do, and set
``MUJOCO_GL=egl`` when it is unset so that rendering works headless.
"""
