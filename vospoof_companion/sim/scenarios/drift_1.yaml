name: drift_1
description: "Sensitivity set (Fig. 18): from the onset the drone drifts 1 deg off the track its GPS shows."
spoof:
  onset_s: 66.0
  rotation_deg: 1.0
