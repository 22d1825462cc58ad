"""lidarcam.datasets.sim: the checkerboard-capture simulator (LiDAR models, scene, rendering)."""
