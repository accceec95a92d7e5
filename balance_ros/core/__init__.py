"""ROS-free core: models, dynamics, equilibria, LQR, optimisation, gain tables, estimation, control law, bag I/O."""
