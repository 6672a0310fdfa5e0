"""The robot: the arm on its lift and the underactuated hand, driven through their joints and read through their sensors."""
