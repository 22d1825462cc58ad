"""lidarcam.datasets: readers for KITTI, capture folders, cone tables; samples; simulator."""
