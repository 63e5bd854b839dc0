# A silent beacon: UAV_B 2 stops answering two-way ranging from 15 s to 45 s. UAV_A 3, 5, 6
# and 7 range to it, so none of their reports can be complete in that window; the scheme keeps
# asking and the UEs they serve see their expected MSE grow. The SIL equals the batch engine.
base: base/paper.yaml
name: silent_beacon
events:
  - {at_s: 15, duration_s: 30, beacon_silent: {beacon: 2}}
expect:
  sil_equals_batch: true
  uav:
    1: {successes: {min: 5}}
