# The slowed Sec. 4.1 on an emulated 4-wheel skid-steer base (see docs/skid_steer.md).
# The diff_drive_base section emulates the held-out base of issue 11: about 50 kg (Husky
# sized: r = 0.165 m, geometric track 0.555 m), traction-limited, driven through Jazzy's
# diff_drive_controller command path (TwistStamped, 0.5 s cmd_vel_timeout, speed and
# acceleration limits), turning at 2/3 of its wheels' rate (effective track 1.5 x the
# geometric one) and sliding out of the turn at 0.1 m x omega, with an odometry that sees
# the slip, published at about 50 Hz with stamps 16-21 ms apart and gaps up to 0.2 s.
# The tracking_controller section holds the settings that suit such a base; drop them for
# the paper's law as printed. omega_scale: 1.5 is for this base only, whose driver converts
# twists with the geometric track: on a calibrated base (one that turns as commanded) it
# over-turns; use config/skid_steer_calibrated.yaml's settings there.
#   unicycle-tracking run config/skid_steer.yaml --plant none \
#     --odom-topic /diff_drive_controller/odom --cmd-vel-topic /diff_drive_controller/cmd_vel
# with the emulated base beside it:
#   diff_drive_base --ros-args --params-file config/skid_steer.yaml \
#     -r odom:=/diff_drive_controller/odom -r cmd_vel:=/diff_drive_controller/cmd_vel
/**:
  ros__parameters:
    scenario: skid_steer
    mode: realtime
    dt: 0.02                 # 50 Hz
    duration: 25.0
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
    start:                   # e0 = (0.4, 0.4, 0.2): the reference starts at the origin
      x: 0.4
      y: 0.4
      theta: 0.2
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
