"""Cameras: the FrameSource protocol, intrinsics, and sources that read files (live devices come with
the daemon). Everything here is I/O at the edge; frames carry the time they were taken."""
