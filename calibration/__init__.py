"""lidarcam.calibration: board detection in images and clouds, extrinsic solve, error report."""
