name: drift_3
description: "Sensitivity set (Fig. 18): from the onset the drone drifts 3 deg off the track its GPS shows."
spoof:
  onset_s: 66.0
  rotation_deg: 3.0
