"""Pure conversions between ROS messages and numpy arrays (the only place that knows field layouts)."""
