"""Window-band segmentation, edge extraction and the ranging pipeline.

May import ``calib`` and ``sim``. (Issues 5 and 6 build it.)
"""
