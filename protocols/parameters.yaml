# Parameter sets of the three algorithms, at the defaults of SPEC §4–6.
# Copy this file, change what you tune, and pass it with --params FILE;
# keys left out keep their defaults. tests/test_protocol_files.py keeps it in step with the code.

iampdm:
  w_safe: 100.0
  w_com: 1.0
  w_ref_ped: 1.0
  w_ref_veh: 1.0
  d_min: 5.0  # [m]
  k_d: 1.0  # [1/s]
  v_max: 13.9  # [m/s]
  a_min: -4.0  # [m/s²]
  a_max: 2.0  # [m/s²]
  # v_ref_veh [m/s]: left out, it follows the vehicle (geometry.v_start, or a scenario's vehicle)
  v_ped_ref: 1.4  # [m/s]
  c: 1.0  # [s]
  horizon: 30
  dt: 0.1  # [s]
  safety_cost: per_stage  # eq. (6c): per_stage (SPEC §4) or paper (one reciprocal over the horizon)
  safe_eps: 0.1  # [m²]
  slack_weight: 1000.0
  intention_band: 0.25  # a change of the intention beyond this restarts the discount of eq. (10)
  discount_onset: pedestrian_standstill  # t_s of eq. (10): pedestrian_standstill (the paper) or deadlock
  deadlock_speed: 0.5  # [m/s] with deadlock: the vehicle waits below this speed
  speed_gain: 0.5  # [1/s]
  solver: fatrop  # one of fatrop, ipopt
  max_iter: 40
  restart_max_iter: 20
  rival_max_iter: 20
  tol: 0.0001
  compiled: true
  fallback_plan_steps: 10
  fallback_decel: -2.5  # [m/s²]
  fallback_jerk: 1.5  # [m/s³]

rbdm:
  tau_rb: 4.0  # [s]
  i_th: 0.5
  v_slow: 3.0  # [m/s]
  k_d: 1.0  # [1/s]
  intention_band: 0.25  # a change of the intention beyond this restarts the discount of eq. (10)
  discount_onset: pedestrian_standstill  # t_s of eq. (10): pedestrian_standstill (the paper) or deadlock
  deadlock_speed: 0.5  # [m/s] with deadlock: the vehicle waits below this speed
  # v_ref_veh [m/s]: left out, it follows the vehicle (geometry.v_start, or a scenario's vehicle)
  a_min: -4.0  # [m/s²]
  a_max: 2.0  # [m/s²]
  speed_gain: 0.5  # [1/s]
  rules: spec  # spec (SPEC §5) or paper (the paper's prose read literally, SPEC §5 note)

nia:
  tau_nia: 6.0  # [s]
  t_nia: 6.0  # [s]
  a_restart: 0.8  # [m/s²]
  # v_ref_veh [m/s]: left out, it follows the vehicle (geometry.v_start, or a scenario's vehicle)
  a_min: -4.0  # [m/s²]
  a_max: 2.0  # [m/s²]
  speed_gain: 0.5  # [1/s]
  stopped_speed: 0.05  # [m/s]
