"""Visual odometry for a downward camera: frames in (with their time and attitude), keyframe steps out.

Pure computation on the images it is given: no clock, no device. See `odometry.VisualOdometry`.
"""
