"""The certified rules of a query, one module each, with the torch form and its numba twin side by side:
``point_classes`` (decided without the network), ``culling`` (bounds of d_c), ``self_bounds`` (the self
term's interval), ``first_order`` (the blend near the robot), ``escape`` (the estimate inside it),
``composite`` (eq. 3 with the bounds, eq. 4). Twins are named after each other (``fine`` / ``fine_nb``);
tests/field/rules/ feeds both the same inputs."""
