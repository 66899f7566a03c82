"""Renderer of synthetic calibration captures and turnout scenes with exact ground truth.

May import ``calib``; never ``estimator``. (Issue 3 builds it.)
"""
