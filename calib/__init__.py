"""Commissioning: the camera model and pure geometry everyone shares, calibration,
the config schema and the fleet store.

Pure geometry (numpy/scipy only): ``calib.shapes``, ``calib.camera``,
``calib.level``, ``calib.ranging``, ``calib.linefit``. Configs: ``calib.config``.
``calib`` never imports ``sim`` or ``estimator``.
"""

__version__ = "0.1.0"
