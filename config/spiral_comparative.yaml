# Petrov & Kralov (2025), Sec. 4.3: the spiral of their comparison with ref. [26].
# v_r = 1 - t/(t + 5) = 5/(t + 5) (m/s), omega_r = 1.2 + 1/(t + 5) (rad/s), q_r(0) = (0, 0, 1).
# The robot starts at (0.4, 0.3, 1). This start lies outside (51), and v_r -> 0 violates
# Assumption 1 as t -> infinity; the loop still converges (about 4 s in the paper).
/**:
  ros__parameters:
    scenario: spiral_comparative
    dt: 0.01
    duration: 15.0
    profile:
      type: terms
      x0: 0.0
      y0: 0.0
      theta0: 1.0
      v_r:
        constant: 0.0
        rational_a: [0.0]
        rational_b: [5.0]
        rational_c: [5.0]
      omega_r:
        constant: 1.2
        rational_a: [0.0]
        rational_b: [1.0]
        rational_c: [5.0]
    start:
      x: 0.4
      y: 0.3
      theta: 1.0
    gains:
      k_e: 1.4
      k_mu: 3.3
