"""A PyBullet workcell for robotic fruit harvesting.

Packages: ``workcell`` (robot, hand, scenes, episodes, CLI), ``perception`` (RGB-D camera and OpenCV
measurement), ``planning`` (OMPL joint-space planning), ``strategy`` (the rough-set / neural grasp
chooser after Li et al.), ``urdf`` (the robot description and its generator).
"""

__version__ = "0.1.0"


def _register_gym_env() -> None:
    """Register ``workcell/FruitPick-v0`` when Gymnasium is loaded, without making every ``import
    workcell`` (and so every CLI call) pay for importing Gymnasium: if it is already imported, now;
    otherwise ``gymnasium.make("workcell.gym_env:workcell/FruitPick-v0")`` imports and registers it."""
    import sys

    if "gymnasium" in sys.modules:
        from workcell.gym_env import register

        register()


_register_gym_env()
