"""lidarcam.datasets.recordings: ROS 1 / ROS 2 bags and stamped folders without ROS, pairing
in time, motion compensation."""

__all__: list[str] = []
