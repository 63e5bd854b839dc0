# A vehicle process crash: at 20 s the process hosting UAV_A 5-8 dies (sil.restart: on-failure,
# four vehicles to a process). The supervisor starts it again, its vehicles boot on the ground,
# the CC flies them back (about 35 s each from the ground to the mission) and re-engages them,
# and the run completes degraded; UAV_A 1-4 are untouched.
base: base/paper.yaml
name: vehicle_crash
slots: 90
sil: {vehicles_per_process: 4, restart: on-failure, vehicle_lost_s: 90}
events:
  - {at_s: 20, vehicle_crash: {uav: 5}}
expect:
  slots: {min: 90}
  sil: {fleet: {vehicles_lost: {max: 0}, reengagements: {min: 4}}}
  uav:
    5: {reengagements: {min: 1}, reengaged_within_s: 50, never_lost: true}
    1: {out_of_control_s: {max: 0}, takeovers: {max: 0}}
