# Petrov & Kralov (2025), Sec. 4.2, Test 1: a straight line, v_r = 1.6 m/s, omega_r = 0.
# The robot starts behind the reference, at e(0) = (-1.7, -1.7, 0.6), mu0 = 0.133.
/**:
  ros__parameters:
    scenario: straight_test1
    dt: 0.01
    duration: 20.0
    profile:
      type: constant_twist
      v: 1.6
      omega: 0.0
      x0: 0.0
      y0: 0.0
      theta0: 0.0
    start:
      x: -1.7
      y: -1.7
      theta: 0.6
    gains:
      k_e: 0.5
      k_mu: 3.3
