"""Pure motion core: BVH, rotations, kinematics, DTW, interpolation, segmentation.

Imports numpy and numba only; nothing from the web, database or worker layers.
"""
