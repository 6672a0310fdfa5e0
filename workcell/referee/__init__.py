"""The referee: the only room that reads the simulator's truth to score outcomes, grades, damage and collisions."""
