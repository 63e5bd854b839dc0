# A whole-radio blackout of 2 s at 30 s, shorter than the setpoint timeout: no report, command
# or telemetry frame crosses, so every UAV_A scheduled then fails to sense and flies on its
# last acceleration target; no vehicle fails safe and the service recovers (a few UE-slots
# over MSE_req while the predictions grow).
base: base/paper.yaml
name: radio_blackout
events:
  - {at_s: 30, duration_s: 2, radio_blackout: {}}
expect:
  sil: {fleet: {failsafes: {max: 0}, vehicles_lost: {max: 0}}}
  service_failure_rate: {max: 0.03}
