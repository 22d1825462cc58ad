"""lidarcam: camera-LiDAR calibration, fusion and range benchmarks from plain files."""

__version__ = "0.1.0"

from lidarcam.errors import CalibrationError, ConfigError, DataError, LidarcamError

__all__ = ["CalibrationError", "ConfigError", "DataError", "LidarcamError", "__version__"]
