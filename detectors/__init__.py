"""lidarcam.detectors: ONNX detector runtime and the label-file detector."""
