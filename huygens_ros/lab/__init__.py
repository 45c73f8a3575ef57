"""A lab's photogate recordings taken in: parsed, cleaned, written as a bag (no ROS needed)."""
