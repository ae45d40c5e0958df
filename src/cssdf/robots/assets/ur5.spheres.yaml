# Fitted by cssdf build (budget 64); max protrusion 0.000 mm of fresh surface samples (hulls of the collision geometry).
robot: ur5
collision_spheres:
  base_link:
  - center: [-0.000234, 0.000188, 0.004835]
    radius: 0.076473
  - center: [0.015213, -0.054566, 0.001342]
    radius: 0.06107
  shoulder_link:
  - center: [-0.000359, -0.001318, -0.011025]
    radius: 0.080854
  - center: [-0.000123, 0.012881, -0.000417]
    radius: 0.082996
  upper_arm_link:
  - center: [0.00168, -0.005476, 0.085625]
    radius: 0.103572
  - center: [0.001779, -0.002658, 0.4146]
    radius: 0.095085
  - center: [-0.004518, -0.023618, 0.202133]
    radius: 0.091975
  - center: [0.000743, -0.00373, 0.003184]
    radius: 0.090176
  - center: [0.002402, -0.005139, 0.313104]
    radius: 0.104187
  - center: [0.002859, 0.040933, 0.196228]
    radius: 0.085428
  forearm_link:
  - center: [-0.004551, 0.011254, 0.216549]
    radius: 0.077831
  - center: [-9.6e-05, 0.001025, 0.297431]
    radius: 0.073145
  - center: [-0.002418, -0.028855, 0.381946]
    radius: 0.060421
  - center: [0.000862, 0.029868, 0.001416]
    radius: 0.069576
  - center: [0.005521, 0.013899, 0.137003]
    radius: 0.073362
  - center: [-0.001453, 0.027456, 0.377122]
    radius: 0.062257
  - center: [-0.003734, 0.018387, 0.062571]
    radius: 0.076127
  wrist_1_link:
  - center: [-0.002294, 0.08911, -0.027397]
    radius: 0.047006
  - center: [-0.000299, 0.097546, 0.019873]
    radius: 0.048719
  - center: [0.002261, 0.064796, 0.009269]
    radius: 0.051603
  wrist_2_link:
  - center: [0.000267, -0.024632, 0.091251]
    radius: 0.046806
  - center: [-0.000482, 0.021985, 0.095953]
    radius: 0.047727
  - center: [0.000566, 0.00376, 0.061514]
    radius: 0.047617
  wrist_3_link:
  - center: [0.000801, 0.060512, 0.00384]
    radius: 0.040374
  - center: [-0.000371, 0.061763, -0.002633]
    radius: 0.040605
  ee_link:
  - center: [-0.010028, 0.002689, -2.0e-06]
    radius: 0.00807
  - center: [-0.009998, -0.002777, 0.0]
    radius: 0.008054
