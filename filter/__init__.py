"""gyroref filter: the real-time 21-state EKF of the paper (METHOD.md sections 1-4)."""
