"""The virtual seven-post rig: the car on four posts in MuJoCo, its force elements, and the lap replay."""
