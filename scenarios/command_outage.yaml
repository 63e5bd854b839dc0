# A command-link outage longer than the autopilot's setpoint timeout: nothing reaches UAV_A 3
# from 20 s to 26 s (sil.failsafe_timeout_s = 3 s). Its autopilot stops receiving acceleration
# targets, fails safe (BRAKE) about 3 s in, and the CC re-engages it (GUIDED) once the link is
# back; the other vehicles never notice.
base: base/paper.yaml
name: command_outage
events:
  - {at_s: 20, duration_s: 6, command_outage: {uav: 3}}
expect:
  sil: {fleet: {failsafes: {min: 1, max: 1}, takeovers: {max: 0}, vehicles_lost: {max: 0}}}
  uav:
    3: {failsafes: {min: 1, max: 1}, reengagements: {min: 1}, never_lost: true}
