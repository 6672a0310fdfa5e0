"""Labs: the grasp lab, the grasp table and the URDF check."""
