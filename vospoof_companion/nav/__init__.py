"""The camera as the vehicle's navigation source (`failsafe.action: camera_nav`): the estimate, pure
(`estimator`), its MAVLink messages (`messages`) and the autopilot parameters it needs (`autopilot_params`).
"""
