# The chaos soak's stack (`unicycle-tracking chaos`, `make chaos`; docs/chaos.md): the
# emulated skid-steer base of config/skid_steer.yaml, a bring-up that waits for run-time
# trajectories, and command limits that the soak's observer checks every command against.
/**:
  ros__parameters:
    scenario: chaos
    mode: realtime
    dt: 0.02                 # 50 Hz
    duration: 600.0
    trajectory:
      initial: none          # the soak sends every trajectory at run time
      max_start_error: .inf  # a respawned base restarts at the origin, far from them
    limits:
      v_max: 0.9
      omega_max: 1.8
      accel_max: 1.5
      alpha_max: 6.0
    cmd_vel_type: twist_stamped
    profile:
      type: terms            # Sec. 4.1 at half speed and half turn rate
      v_r:
        constant: 0.8
        sin_amplitude: [-0.05]
        sin_frequency: [1.0]
      omega_r:
        constant: 0.0
        sin_amplitude: [0.25]
        sin_frequency: [0.25]
    start:                   # the base starts (and restarts) at the origin
      x: 0.0
      y: 0.0
      theta: 0.0
    gains:
      k_e: 0.5
      k_mu: 3.3
reference_generator:
  ros__parameters:
    reference_rate: 100.0
tracking_controller:
  ros__parameters:
    control_trigger: odom    # one command per odometry message, aligned to its stamp
    alpha_dot: measured      # alpha' from the measured alpha over the odometry stamps
    omega_scale: 1.5         # the base turns at 1 / 1.5 of what its driver is told
    slip_compensation: icr   # estimate the centre of rotation, steer for the slide
diff_drive_base:
  ros__parameters:
    base:
      wheel_radius: 0.165
      wheel_separation: 0.555          # the geometric track, as the driver converts
      wheel_speed_max: 7.0             # rad/s per side (1.16 m/s at the rim), both sides scaled
      motor_time_constant: 0.1         # a 50 kg base answers slower than the default
      yaw_efficiency: 0.6667           # effective track 1.5 x the geometric one
      lateral_slip: 0.1                # slides out of the turn at 0.1 m x omega
      odom_source: ground_truth        # an odometry that sees the slip
      linear_speed_max: 1.0            # diff_drive_controller's limits (traction-limited)
      angular_speed_max: 2.0
      linear_accel_max: 1.0
      angular_accel_max: 3.0
      cmd_timeout: 0.5                 # cmd_vel_timeout
      odom_rate: 54.05                 # 18.5 ms nominal ...
      odom_jitter: 0.0025              # ... +- 2.5 ms: 16-21 ms apart
      odom_gap_rate: 0.5               # a gap every 2 s on average ...
      odom_gap_max: 0.2                # ... up to 0.2 s: about 51 Hz overall
