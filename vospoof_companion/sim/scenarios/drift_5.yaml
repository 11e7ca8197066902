name: drift_5
description: "Sensitivity set (Fig. 18): from the onset the drone drifts 5 deg off the track its GPS shows."
spoof:
  onset_s: 66.0
  rotation_deg: 5.0
