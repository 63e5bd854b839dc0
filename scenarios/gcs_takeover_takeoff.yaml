# A ground-station takeover during take-off: 3 s into the flight phase another station switches
# climbing UAV_A 2 to LOITER. The CC notices the take-off cut short, starts that vehicle's flight
# phase again, and the mission begins with every vehicle at its hovering point.
base: base/paper.yaml
name: gcs_takeover_takeoff
events:
  - {at_s: 3, during: takeoff, gcs_mode: {uav: 2, mode: LOITER}}
expect:
  slots: {min: 60}
  service_failure_rate: {max: 0.01}
  sil: {fleet: {vehicles_lost: {max: 0}, failsafes: {max: 0}}}
  uav:
    2: {never_lost: true, out_of_control_s: {max: 0}}
