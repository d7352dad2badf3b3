"""AGV simulator: kinematics, world with random obstacles, range sensor, collisions."""
