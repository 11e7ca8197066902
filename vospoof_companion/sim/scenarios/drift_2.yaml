name: drift_2
description: "Sensitivity set (Fig. 18): from the onset the drone drifts 2 deg off the track its GPS shows."
spoof:
  onset_s: 66.0
  rotation_deg: 2.0
