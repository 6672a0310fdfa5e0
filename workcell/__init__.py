"""A PyBullet workcell for robotic fruit harvesting.

Packages: ``workcell`` (robot, hand, scenes, episodes, CLI), ``perception`` (RGB-D camera and OpenCV
measurement), ``planning`` (OMPL joint-space planning), ``strategy`` (the rough-set / neural grasp
chooser after Li et al.), ``urdf`` (the robot description and its generator).
"""

__version__ = "0.1.0"
