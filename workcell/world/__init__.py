"""The simulated world (the truth): the orchard, fruit on breakable stems, the bins and the scene that assembles them with the robot."""
