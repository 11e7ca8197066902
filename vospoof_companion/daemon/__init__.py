"""The companion daemon: the live driver of the pipeline, on a MAVLink link and a camera."""
