name: incremental
description: "Paper scenario 3 (Table 5): the GPS track turns by 1 deg more every keyframe step (21 m) while the drone flies straight."
spoof:
  onset_s: 66.0
  rate_deg_per_step: 1.0
