control:
  action_clip: 1.0
  action_space: full
  delta_feet: 0.05
  delta_feet_z: 0.01
  delta_omega: 0.5
  delta_pos: 0.05
  delta_rpy: 0.1
  delta_vel: 0.3
  residual_filter: 0.0
controller:
  kp_pos:
  - 40.0
  - 40.0
  - 150.0
  kd_vel:
  - 12.0
  - 12.0
  - 25.0
  kp_rot:
  - 50.0
  - 50.0
  - 50.0
  kd_rot:
  - 10.0
  - 10.0
  - 10.0
  lin_acc_min:
  - -30.0
  - -30.0
  - -10.0
  lin_acc_max:
  - 30.0
  - 30.0
  - 40.0
  ang_acc_max: 20.0
  mu: 0.6
  f_min: 10.0
  f_max: null
  f_max_scale: 1.0
  qp_weights:
  - 1.0
  - 1.0
  - 10.0
  - 100.0
  - 30.0
  - 1.0
  qp_reg: 0.0001
  qp_torque_limits: true
  qp_warm_start: true
  qp_deferred_cold_solves: false
  qp_max_iter: 20
  qp_solver: fused
  backend: warp
  swing:
    kp: 60.0
    kd: 2.0
    clearance: 0.07
    raibert_velocity_gain: 0.03
    landing_clip_x: 0.15
    landing_clip_y: 0.08
    landing_clearance: 0.0
    obstacle_clearance: 0.06
    terrain_samples: 8
    track_swing_velocity: true
    jacobian_damping: 0.001
    clip_to_torque_limits: true
  flight_clearance: 0.03
  raibert_stance_max: 0.24
  reach_down: 0.03
  torque_speed_limit: true
  early_lift_off_window: 0.06
curriculum:
  enabled: true
  levels: 10
  start_level: 2
domain_rand:
  friction_range:
  - 0.5
  - 1.25
  max_push_vel_xy: 0.3
  motor_strength_range:
  - 0.9
  - 1.1
  payload_com_range: 0.02
  payload_mass_range:
  - -1.0
  - 2.0
  push_interval_s: 3.0
  push_robots: true
  randomize_friction: true
  randomize_motor_strength: true
  randomize_payload: true
  randomize_torque_delay: true
  start_ang_vel: 0.2
  start_lin_vel: 0.1
  torque_delay_ms:
  - 0.0
  - 10.0
env:
  compile_backend: null
  decimation: 5
  episode_length_s: 10.0
  nconmax: null
  njmax: null
  num_envs: 4096
  num_envs_cpu: 8
  num_envs_play: 64
  overflow: warn
  physics_dt: 0.002
noise:
  add_noise: true
  noise_level: 1.0
  scales:
    ang_vel: 0.2
    com_pos: 0.01
    foot_pos: 0.005
    joint_pos: 0.01
    joint_vel: 1.5
    lin_vel: 0.1
    rpy: 0.02
normalization:
  clip_observations: 100.0
reference:
  builder:
    model:
      mass: 16.085
      gravity: 9.81
      stance_height: 0.316384325077969
      f_max:
      - 162.058398150502
      - 162.058398150502
      - 162.058398150502
      - 162.058398150502
      z_min: 0.22298541206595524
      z_max: 0.37160103393279764
      mu: 0.6
      takeoff_speed_max: 2.205048281539803
      stance_travel_max: 0.4441342712495345
      foot_x_front: 0.17401587622005746
      foot_x_rear: -0.21278412377994252
      foot_radius: 0.022
      leg_length_extended: 0.38917019523408125
      com_above_thigh: -0.018615674922031034
    pronk:
      beta: 0.12
      gamma: 0.5
      stance_time: 0.25
    trot:
      period: 0.4
      duty: 0.6
      accel: 1.5
    transition: null
    optimize_transitions: true
    transition_time_guess: 0.25
    pronk_steep:
      beta: 0.03
      gamma: 0.72
      stance_time: 0.3
    pronk_ladder_steps: 11
    approach_by_trot: true
    trot_lead_in: 0.1
    landing_settle: 0.06
    foot_lead_time: 0.12
    foot_lead_max: 0.15
    edge_margin: 0.02
    jump_entry_speed_max: 0.8
    jump_friction_use: 0.9
    jump_restep_time: 0.08
    jump_restep_span: 0.25
    jump_restep_required_span: 0.4
    chain_restep_swing: 0.12
    chain_restep_margin: 0.02
    chain_restep_min: 0.06
    chain_restep_span: 0.25
    chain_restep_both: true
    jump_crouch_max: 0.06
    jump_crouch_time: 0.4
    reach_margin: 0.03
    reach_margin_fallback: 0.0
    chain_crouch: true
    touchdown_margin: 0.07
    step_up_touchdown_at_stance: true
    trot_speed_max: 2.0
    terrain_margin: 1.0
  contact_threshold: 5.0
  controller_horizon_spacing: 5
  controller_horizon_steps: 50
  horizon_spacing: 25
  horizon_steps: 10
  library_size: 4096
  library_size_cpu: 16
  random_start: true
  sampler:
    n_primitives:
    - 2
    - 5
    type_weights:
    - 0.15
    - 0.45
    - 0.4
    start_speed:
    - 0.0
    - 0.0
    stand_duration:
    - 0.3
    - 1.0
    trot_duration:
    - 1.5
    - 3.0
    trot_speed:
    - 0.3
    - 1.2
    jump_distance:
    - 0.15
    - 0.6
    jump_height:
    - 0.0
    - 0.1
    p_height: 0.3
    jump_gap:
    - 0.05
    - 0.15
    p_gap: 0.2
    gaps_clear_every_foot: true
    repeat:
    - 1
    - 3
    rest_duration:
    - 0.3
    - 1.0
    max_retries: 50
    max_terrain_blocks: 8
  seed: 0
  touchdown_window: 25
rewards:
  scales:
    action_rate: -0.05
    alive: 0.2
    completion: 100.0
    contact_match: 0.2
    landing: 50.0
    lift_off_vel: 50.0
    qp_failure: -1.0
    residual: -0.1
    termination: -1000.0
    torques: -1.0e-06
    tracking_ang_vel: 0.5
    tracking_lin_vel: 1.0
    tracking_pos: 5.0
    tracking_pos_sq: 0.0
    tracking_rpy: 0.5
  tracking_sigma:
    ang_vel: 1.0
    landing: 0.01
    lift_off_vel: 0.25
    lin_vel: 0.25
    pos: 0.001
    pos_sq: 0.01
    rpy: 0.05
  tracking_weights:
    ang_vel:
    - 0.5
    - 0.5
    - 0.5
    lin_vel:
    - 1.0
    - 1.0
    - 1.0
    pos:
    - 1.0
    - 1.0
    - 1.0
    rpy:
    - 1.0
    - 1.0
    - 0.5
termination:
  fall:
    max_tilt_deg: 60.0
    min_base_height: 0.05
    base_contact: true
  max_position_error: 0.35
  max_tilt_error_deg: 35.0
  reference_end_is_time_out: true
