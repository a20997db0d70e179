"""gyroref compare: score real-time bias estimates against the smoothed reference; studies; CLI."""
