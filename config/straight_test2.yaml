# Petrov & Kralov (2025), Sec. 4.2, Test 2: the straight line of Test 1 with smaller gains,
# which enlarge the admissible start region and slow convergence (k_e = 0.2 vs 0.5).
# The robot starts at e(0) = (-4.5, -4.5, 0.6), mu0 = 0.127.
/**:
  ros__parameters:
    scenario: straight_test2
    dt: 0.01
    duration: 40.0
    profile:
      type: constant_twist
      v: 1.6
      omega: 0.0
      x0: 0.0
      y0: 0.0
      theta0: 0.0
    start:
      x: -4.5
      y: -4.5
      theta: 0.6
    gains:
      k_e: 0.2
      k_mu: 0.7
