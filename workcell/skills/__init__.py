"""The robot's skills: planning and moving, grasp poses, weighing, perception set-up; they act on sensor readings."""
