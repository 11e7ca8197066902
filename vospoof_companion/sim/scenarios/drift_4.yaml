name: drift_4
description: "Sensitivity set (Fig. 18): from the onset the drone drifts 4 deg off the track its GPS shows."
spoof:
  onset_s: 66.0
  rotation_deg: 4.0
