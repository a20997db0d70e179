"""gyroref smoother: the offline GTSAM reference smoother (see README and METHOD.md section 6)."""
