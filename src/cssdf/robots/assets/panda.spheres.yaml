# Fitted by: cssdf spherize panda --out src/cssdf/robots/assets/panda.spheres.yaml --budget 64 
# Conservative: max protrusion of 30000 fresh surface samples per link 0.000 mm (hulls of the collision geometry).
robot: panda
collision_spheres:
  panda_link0:
  - center: [-0.001198, -0.00034, 0.014568]
    radius: 0.097905
  - center: [-0.075066, -0.000535, 0.017322]
    radius: 0.093933
  - center: [-0.007873, -0.008079, 0.087796]
    radius: 0.085858
  panda_link1:
  - center: [0.001031, -0.074126, -0.00745]
    radius: 0.066826
  - center: [-0.000182, -0.0005, -0.161347]
    radius: 0.067066
  - center: [0.000318, -0.04842, -0.096659]
    radius: 0.07835
  - center: [-0.002902, 0.009425, -0.083477]
    radius: 0.071407
  - center: [-0.000223, -0.027735, -0.007038]
    radius: 0.072536
  panda_link2:
  - center: [0.001021, -0.152265, 0.006223]
    radius: 0.075135
  - center: [-0.000135, -0.002065, 0.052886]
    radius: 0.080303
  - center: [0.000274, -0.069579, 0.028912]
    radius: 0.083552
  panda_link3:
  - center: [0.000184, 0.000184, -0.078133]
    radius: 0.072314
  - center: [0.080536, 0.042446, -0.00454]
    radius: 0.077451
  - center: [0.052478, 0.027308, -0.063031]
    radius: 0.070598
  - center: [0.033429, 0.023763, -0.01019]
    radius: 0.066744
  panda_link4:
  - center: [-0.001515, 0.000912, 0.042462]
    radius: 0.07324
  - center: [-0.036616, 0.041115, 0.023771]
    radius: 0.078609
  - center: [-0.08051, 0.079983, 0.001367]
    radius: 0.073711
  panda_link5:
  - center: [0.000199, 0.037236, -0.159765]
    radius: 0.081939
  - center: [-0.001704, 0.04257, -0.075523]
    radius: 0.079045
  - center: [3.7e-05, 0.064317, -0.009403]
    radius: 0.076007
  - center: [0.000131, 0.001253, -0.223811]
    radius: 0.06803
  panda_link6:
  - center: [0.007666, -0.0026, 0.009407]
    radius: 0.063488
  - center: [0.087774, 0.037671, -0.003286]
    radius: 0.056665
  - center: [0.078198, -0.024849, 0.004604]
    radius: 0.062927
  - center: [0.038492, 0.033679, 0.014126]
    radius: 0.053943
  panda_link7:
  - center: [0.03143, 0.03242, 0.075425]
    radius: 0.05344
  - center: [-0.003151, -0.003723, 0.074877]
    radius: 0.052368
  panda_hand:
  - center: [-0.002178, -0.019295, 0.021872]
    radius: 0.057743
  - center: [0.000812, 0.07086, 0.028255]
    radius: 0.047042
  - center: [0.000852, -0.071999, 0.022533]
    radius: 0.052985
  - center: [-0.001391, 0.034049, 0.025612]
    radius: 0.048052
  panda_leftfinger:
  - center: [0.000231, 0.009412, 0.036073]
    radius: 0.014336
  - center: [-0.000553, 0.008397, 0.004545]
    radius: 0.015204
  - center: [-0.000453, 0.018562, 0.019307]
    radius: 0.015242
  - center: [-8.0e-06, 0.007552, 0.048541]
    radius: 0.014276
  - center: [0.000279, 0.021102, 0.007185]
    radius: 0.015303
  panda_rightfinger:
  - center: [0.005891, -0.014197, 0.004234]
    radius: 0.014383
  - center: [0.000169, -0.018733, 0.016632]
    radius: 0.015479
  - center: [-3.0e-06, -0.009641, 0.034924]
    radius: 0.014922
  - center: [0.0, -0.007513, 0.048182]
    radius: 0.014243
  - center: [-0.006681, -0.014365, 0.004511]
    radius: 0.014528
