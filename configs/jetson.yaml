# Jetson (Orin/Xavier) with a CSI camera through GStreamer/Argus (`vospoof-companion install` adds the
# Jetson drop-in, vospoof_companion/install/jetson-argus.conf) and the autopilot on /dev/ttyTHS1.
# Create the venv with --system-site-packages so the system OpenCV (with GStreamer) is used.
mavlink:
  connect: /dev/ttyTHS1,921600
camera:
  source: "gst:nvarguscamerasrc ! video/x-raw(memory:NVMM),width=1280,height=720,framerate=30/1 ! nvvidconv ! video/x-raw,format=BGRx ! videoconvert ! video/x-raw,format=BGR ! appsink drop=true max-buffers=1"
  width: 1280
  height: 720
  fps: 30.0
  stabilized: true
failsafe:
  action: ekf_source_set
  source_set: 2  # EK3_SRC2_* configured for optical flow / external nav, without GPS
