# Raspberry Pi with a CSI camera (libcamera, picamera2) fixed to the airframe, looking down: roll and
# pitch are compensated from ATTITUDE, so ask for ATTITUDE at 25 Hz. mavlink-router shares the UART.
mavlink:
  connect: udp:127.0.0.1:14560  # a mavlink-router UDP endpoint: [UdpEndpoint vospoof] Mode=Normal Port=14560
  stream_rates_hz:
    ATTITUDE: 25.0
camera:
  source: picamera2
  width: 640
  height: 480
  fps: 30.0
  stabilized: false
failsafe:
  action: mode
  mode: ALT_HOLD  # ArduCopter: stops following the (spoofed) position; the pilot takes over
  require_armed: true
