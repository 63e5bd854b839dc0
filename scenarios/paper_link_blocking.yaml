# The paper's intermittent link blocking (Sec. V-C, Fig. 10-11) as timed events: the sensing
# links of UAV_A 4, 6 and 7 are blocked during 63-72 s, 98-103 s and 20-24 s. The proposed
# scheme keeps sensing the blocked UAV_A and catches up as soon as the links return, and the
# SIL reproduces the batch engine exactly. Event times are sim time, the start of a slot; the
# paper labels a slot by its end, so its "63-72 s" is at_s 62 for 10 s.
base: base/link_blocking.yaml
name: paper_link_blocking
faults: {blocked_links: []}
events:
  - {at_s: 62, duration_s: 10, sensing_block: {uav: 4}}
  - {at_s: 97, duration_s: 6, sensing_block: {uav: 6}}
  - {at_s: 19, duration_s: 5, sensing_block: {uav: 7}}
expect:
  sil_equals_batch: true
  service_failure_rate: {max: 0.02}
  uav:
    4: {successes: {min: 10}}
