"""effcomm."""
