# Petrov & Kralov (2025), Sec. 4.1: tracking a curvilinear trajectory.
# v_r = 1.6 - 0.1 sin t (m/s), omega_r = 0.5 sin(0.25 t) (rad/s), q_r(0) = (0, 0, 0).
# The robot starts ahead of the reference, at e(0) = (1.2, 1.2, 0.3), mu0 = 0.420.
/**:
  ros__parameters:
    scenario: curvilinear
    dt: 0.01
    duration: 20.0
    profile:
      type: terms
      x0: 0.0
      y0: 0.0
      theta0: 0.0
      v_r:
        constant: 1.6
        sin_amplitude: [-0.1]
        sin_frequency: [1.0]
      omega_r:
        constant: 0.0
        sin_amplitude: [0.5]
        sin_frequency: [0.25]
    start:
      x: 1.2
      y: 1.2
      theta: 0.3
    gains:
      k_e: 0.5
      k_mu: 3.3
