"""Camera front-end (no ROS): images + intrinsics -> matched unit bearings for the solver.

camera (pixels -> bearings), matching (SIFT/ORB, ratio test, mutual check, grid bucketing),
keyframes (which earlier view a frame is matched against), images (decoded arrays -> 8-bit gray),
pipeline (frames -> CameraMatches).
"""
