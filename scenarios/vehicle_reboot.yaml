# An autopilot reboot mid-run: UAV_A 5's autopilot goes down at 15 s for 3 s. Its motors stop
# with it, so it falls; it boots disarmed on the ground, the CC sees a disarmed vehicle, flies
# its flight phase again (arm, take-off, transit back to its hovering point) and re-engages it.
# The vehicle is out of the CC's control for the fall, the boot and the climb back (about
# a minute at 50 m: slots 90 leave time for it), so sil.vehicle_lost_s is raised to call that
# degraded, not lost.
base: base/paper.yaml
name: vehicle_reboot
slots: 90
sil: {vehicle_lost_s: 90}
events:
  - {at_s: 15, duration_s: 3, autopilot_reboot: {uav: 5}}
expect:
  sil: {fleet: {vehicles_lost: {max: 0}}}
  uav:
    5: {reengagements: {min: 1}, reengaged_within_s: 50, never_lost: true}
    4: {takeovers: {max: 0}, failsafes: {max: 0}, out_of_control_s: {max: 0}}
