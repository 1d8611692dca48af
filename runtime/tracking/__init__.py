"""Deep SORT for berries: Kalman filter, matching, track and tracker modules."""
