# A ground-station takeover mid-mission: at 20 s another station on UAV_A 6's link switches it
# to LOITER. The CC counts a takeover (not a failsafe: the vehicle is healthy), sets GUIDED again
# and re-engages it within a few seconds (the CC sees the mode a slot or two late: it polls
# HEARTBEAT once a slot); nobody else is touched.
base: base/paper.yaml
name: gcs_takeover_mission
events:
  - {at_s: 20, gcs_mode: {uav: 6, mode: LOITER}}
expect:
  sil: {fleet: {takeovers: {min: 1, max: 1}, failsafes: {max: 0}, vehicles_lost: {max: 0}}}
  uav:
    6: {takeovers: {min: 1, max: 1}, reengagements: {min: 1}, reengaged_within_s: 8, never_lost: true}
