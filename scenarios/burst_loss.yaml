# Burst loss: UAV_A 2's three sensing links fade in and out as a Gilbert-Elliott channel (per
# slot G -> B with p = 0.5, B -> G with r = 0.2: bad 71 % of the time, bursts of 5 slots on
# average) from 10 s to 50 s. The proposed scheme keeps scheduling UAV_A 2 until a report gets
# through (17 schedules instead of 9 without the burst, 10 of them lost), so no UE breaks its
# MSE requirement, and the SIL still equals the batch engine.
base: base/paper.yaml
name: burst_loss
events:
  - {at_s: 10, duration_s: 40, burst_loss: {uav: 2, p: 0.5, r: 0.2}}
expect:
  sil_equals_batch: true
  service_failure_rate: {max: 0.0}
  uav:
    2: {schedules: {min: 14}, successes: {max: 8}}
