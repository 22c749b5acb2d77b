"""Layer 5, analysis of a computed movement.

- :mod:`solver.analysis.kinematics`  speed, curvature, power law, hand-path features
- :mod:`solver.analysis.terms`       the value of each term of a weighted-sum cost
"""
