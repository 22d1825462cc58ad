"""lidarcam.fusion: LiDAR points into 2-D boxes, distance and position per object."""
