"""SCARA kinematics, the hybrid visual controller and the picking state machine."""
