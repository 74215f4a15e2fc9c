# A starting point for driving a real differential-drive base (see README, "Driving a real
# base"). Run the reference generator, the controller and the recorder with this file; the
# base's own driver provides odom and consumes cmd_vel:
#   unicycle-tracking run config/real_base.yaml --plant none \
#     --odom-topic /diff_drive_controller/odom --cmd-vel-topic /diff_drive_controller/cmd_vel
# Start small: a slow figure-eight, low gains, hard limits, and the reference anchored to
# wherever the robot stands when the controller is activated.
/**:
  ros__parameters:
    scenario: real_base
    mode: realtime
    dt: 0.02                 # 50 Hz control period
    duration: 60.0
    cmd_vel_type: twist_stamped   # ros2_control diff_drive_controller (Jazzy): TwistStamped
    odom_frame_id: odom
    base_frame_id: base_link
    profile:
      type: figure_eight
      a: 1.5                 # m
      b: 0.75                # m
      period: 40.0           # s; peak speed about 0.36 m/s
    start:                   # unused without our plant
      x: 0.0
      y: 0.0
      theta: 0.0
    gains:
      k_e: 0.4
      k_mu: 2.0
    # Here, not in tracking_controller: the controller limits its commands, and the
    # reference generator refuses (or, with trajectory.retime, slows down) a received
    # trajectory that needs more (docs/trajectories.md).
    limits:
      v_max: 0.5             # m/s
      omega_max: 1.5         # rad/s
      accel_max: 1.0         # m/s^2
      alpha_max: 3.0         # rad/s^2
reference_generator:
  ros__parameters:
    reference_rate: 50.0
tracking_controller:
  ros__parameters:
    control_trigger: odom    # one command per odometry message, aligned to its stamp
    odom_timeout: 0.25       # stop the robot when odometry is older than this
    anchor_to_robot: true
