"""
ROS-free core: models, dynamics, equilibria, LQR, optimisation, gain tables, estimation.

Control law, bag I/O.
"""
