"""relpose_ros: certifiably globally optimal two-view relative pose (Briales et al., CVPR 2018) for ROS 2."""

__version__ = "0.1.0"
