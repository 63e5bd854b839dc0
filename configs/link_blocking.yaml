# Sec. V-C, intermittent link blocking: the sensing links of UAV_A 4, 6 and 7 are blocked
# during 63-72 s, 98-103 s and 20-24 s (UAV_A numbered from 1 as in the paper).
name: link_blocking
slots: 120
seed: 2   # scenario seed (README: how it was chosen)
geometry:
  hovering_points_m:
    - [1000, 0]
    - [785, 715]
    - [-980, 724]
    - [-951, 164]
    - [-382, 990]
    - [758, -624]
    - [-836, -820]
    - [172, -977]
  altitude_m: 50
  beacon_count: 8
  beacon_circle_radius_m: 2000
  beacon_first_angle_deg: 0
  beacon_to_bs_distance_m: 1000
  ue_count: 15
  ue_square_side_m: 1000
  ue_seed: 19   # chosen so that UE 1 is served by UAV_A 4, 6, 7 as in Fig. 10-11
radio:
  tx_power_dbm: 30
  noise_power_dbm: -107
  path_gain_db_at_1m: -60
  path_loss_exponent: 2
  data_bits: 256
  max_blocklength_symbols: 2000
sensing:
  range_variance_m2: 1.0
  velocity_std_mps: 0.5
  acceleration_std_mps2: 0.1
positioning:
  ue_range_variance_m2: 1.0
  serving_uavs: 3
  mse_req_m2: 100
dynamics:
  slot_s: 1.0
  lag_time_constant_s: 0.01
  process_noise_intensity_x_m2ps3: 0.25
  process_noise_intensity_y_m2ps3: 0.25
control:
  lqr_state_weights: [1, 1, 1, 1, 1, 1]
  lqr_input_weights: [1, 1]
scheme:
  name: proposed
  scaling_factor: 0.8
  success_rate: 0.95
  periodic_interval_slots: 7
faults:
  blocked_links:
    - {uav: 4, from_s: 63, to_s: 72}
    - {uav: 6, from_s: 98, to_s: 103}
    - {uav: 7, from_s: 20, to_s: 24}
