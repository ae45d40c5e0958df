# Fitted by cssdf build (budget 64) for tests/build/two_link.urdf; max protrusion 0.000 mm.
robot: two_link
collision_spheres:
  base:
  - center: [-9.0e-06, 3.0e-06, 0.049997]
    radius: 0.095177
  upper:
  - center: [0.292838, -0.001298, 0.001536]
    radius: 0.058304
  - center: [0.211189, 0.001012, -0.001041]
    radius: 0.057582
  - center: [0.137237, -0.001614, -0.000513]
    radius: 0.053707
  - center: [0.366908, 0.00045, -0.000122]
    radius: 0.053243
  - center: [0.022692, -0.000224, -0.000312]
    radius: 0.04738
  - center: [0.075093, 0.001356, 0.000782]
    radius: 0.050381
  fore:
  - center: [0.022028, 0.000185, 0.00027]
    radius: 0.038527
  - center: [0.172117, -0.00064, -0.000147]
    radius: 0.042025
  - center: [0.069326, -0.001048, -0.001149]
    radius: 0.039943
  - center: [0.119267, 0.001112, 0.00061]
    radius: 0.039891
  - center: [0.277066, 0.000165, 0.000195]
    radius: 0.038828
  - center: [0.22746, 0.000481, -0.000225]
    radius: 0.040905
