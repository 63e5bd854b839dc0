# fig12a_continuous_r06 (Fig. 12a-14a); produced by the batch engine; scheme continuous; base scenario configs/paper.yaml with positioning.mse_req_m2=36
# run as 4 independent chunks of 250000 slots with seeds 2, 3, 4, 5 (counts summed)
name: paper
slots: 1000000
seed: 2
geometry:
  hovering_points_m:
  - - 1000.0
    - 0.0
  - - 785.0
    - 715.0
  - - -980.0
    - 724.0
  - - -951.0
    - 164.0
  - - -382.0
    - 990.0
  - - 758.0
    - -624.0
  - - -836.0
    - -820.0
  - - 172.0
    - -977.0
  altitude_m: 50.0
  beacon_count: 8
  beacon_circle_radius_m: 2000.0
  beacon_first_angle_deg: 0.0
  beacon_to_bs_distance_m: 1000.0
  ue_positions_m: null
  ue_count: 15
  ue_square_side_m: 1000.0
  ue_seed: 19
  origin_lat_deg: -35.363261
  origin_lon_deg: 149.16523
  origin_alt_m: 584.0
radio:
  tx_power_dbm: 30.0
  noise_power_dbm: -107.0
  path_gain_db_at_1m: -60.0
  path_loss_exponent: 2.0
  data_bits: 256
  max_blocklength_symbols: 2000
  integer_blocklength: false
sensing:
  range_variance_m2: 1.0
  velocity_std_mps: 0.5
  acceleration_std_mps2: 0.1
  ml_tolerance_m: 0.0001
  ml_max_iterations: 20
positioning:
  ue_range_variance_m2: 1.0
  serving_uavs: 3
  mse_req_m2: 36.0
  ils_tolerance_m: 0.0001
  ils_max_iterations: 20
dynamics:
  slot_s: 1.0
  lag_time_constant_s: 0.01
  process_noise_intensity_x_m2ps3: 0.25
  process_noise_intensity_y_m2ps3: 0.25
  accel_limit_mps2: 100.0
  discretisation: exact
control:
  lqr_state_weights:
  - 1.0
  - 1.0
  - 1.0
  - 1.0
  - 1.0
  - 1.0
  lqr_input_weights:
  - 1.0
  - 1.0
scheme:
  name: continuous
  scaling_factor: 0.8
  success_rate: 0.95
  periodic_interval_slots: 7
  options: {}
faults:
  blocked_links: []
  forced_loss_rate: 0.0
  command_loss_rate: 0.0
  added_latency_ms: 0.0
events: []
expect: null
sil:
  key_prefix: scc
  router_listen: null
  tls:
    mode: auto
    names: []
    certificate: null
    private_key: null
    root_ca: null
  signing_key_file: null
  autopilot: ardupilot
  command_rate_hz: 10.0
  mission_telemetry_interval_s: null
  report_deadline_fraction: 0.5
  lockstep_timeout_s: 20.0
  failsafe_timeout_s: 3.0
  connect_timeout_s: 180.0
  arrival_tolerance_m: 1.0
  flight_timeout_s: 300.0
  vehicle_lost_s: 10.0
  failsafe_action: brake
  vehicles_per_process: 1
  restart: 'no'
  max_restarts: 3
  vehicles: []
