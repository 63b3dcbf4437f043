# Closed-loop realization of asynchronous action chunks (paper, Sec. V; schema:
# pipeline/config/schema.py RuntimeConfig).  The bundle deploys `realization`;
# the evaluate stage compares mpar, nominal_time and rtc_direct.
realization: mpar
chunk_len: 10  # the data contract: a_{t,k}, k = 0..9
chunk_dt: 0.25  # s_k = (k + 1) * 0.25 s
t_target: 0.3  # s: t_h = max(t_o + t_target, t_r + t_lead)
t_lead: 0.1  # s reserved for planning and validation
rtc_exec_horizon: 4  # RTC-Direct's execution horizon s (chunk entries)
obs_period: 0.25  # s: the policy is asked at most this often (one chunk in flight)
projection:  # W(s_nom) = [s_nom - back, s_nom + ahead] and the acceptance rule (eq. 3)
  back: 0.5
  ahead: 0.5
  min_improvement: 0.1  # D(s_hat) must be 10% below D(s_nom)
  max_disagreement: 400.0  # recovery bound on D(s_hat)
bridge:  # C2 bridge candidates: s_join = s_hat + rate * T_b
  durations: [0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 1.2]
  rates: [1.0, 0.6]
  min_suffix: 0.5  # s of path that must remain after the join
realize:  # progress-parameterised MINCO (eq. 5-6)
  intervals: 4  # M tracking intervals after the join
  max_iter: 12  # L-BFGS iterations (25 gives the same tracking, +6 ms)
  cross_track: 400.0  # J_cont weights (per m^2 s): cross-track above along-track
  along_track: 40.0
limits:  # J_feas and the dense check before commitment
  v_max: 0.8  # m/s
  a_max: 1.2  # m/s^2
  tilt_max: 0.4  # rad
  body_rate_max: 1.5  # rad/s
  yaw_rate_max: 1.0  # rad/s
  joint_rate_fraction: 1.0  # of the servo rate limits
  opt_tighten: 0.1  # the optimiser targets limits 10% inside the checked ones
  clearance: 0.03  # m, base body vs the static scene
  whole_body: true  # links, gripper and held object vs the skill's obstacle groups (the expert's margins)
  whole_body_check: 0.5  # the dense check before commitment keeps half of those margins
latency:  # C0-C3 (Sec. VII-C) on the simulated clock
  native: distribution  # or measured: the source's own inference time
  native_median: 0.08  # s, native inference + communication
  native_log_sd: 0.2
  native_min: 0.03
  hold: 0.25  # s, C3's command stall
  hold_window: [1.0, 4.0]  # s, when it may start
oracle:  # noise of the oracle chunk source (trained-form standard deviations)
  noise_pos: 0.0
  noise_yaw: 0.0
  noise_joint: 0.0
recovery:  # the mission executor's retry after a detected failure (eval variant full+recovery)
  max_attempts: 2  # tries of one local skill, the first included
  online_update: true  # re-observe with the cameras and update the Scene Graph first
