# A latency spike in real time: from 4 s to 9 s every datagram to UAV_A 2 waits 400 ms +- 150 ms
# (uniform jitter) on its command link. Its acceleration targets arrive late but well inside
# the autopilot's setpoint timeout (3 s), so it never fails safe and the CC keeps it; the
# sensing reports (on the beacon links) are on time, so no slot misses its deadline.
# Real time only (lockstep has no wall-clock latency): scc check runs it in real time. A low
# hovering altitude keeps the real-time take-off short.
base: base/paper.yaml
name: latency_spike
slots: 14
geometry: {altitude_m: 10}
events:
  - {at_s: 4, duration_s: 5, command_latency: {uav: 2, latency_ms: 400, jitter_ms: 150}}
expect:
  sil:
    deadline_misses: {max: 0}
    fleet: {failsafes: {max: 0}, vehicles_lost: {max: 0}}
    link: {command_delayed_event: {min: 40}}     # 5 s of 10 Hz setpoints (and requests)
  uav:
    2: {failsafes: {max: 0}, never_lost: true}
