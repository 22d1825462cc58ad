"""lidarcam.detectors: ONNX detector runtime and the label-file detector.

Public API::

    from lidarcam.detectors import load_detector, label_detections, Detection

    det = load_detector("default")              # bundled YOLOX-Nano (COCO, Apache-2.0)
    det = load_detector("yolov8n.onnx", conf=0.25, classes=["car", "person"])
    for d in det(image_bgr):                    # (H, W, 3) uint8 BGR
        print(d.label, d.score, d.box_xyxy)     # box in pixels of image_bgr

    from lidarcam.detectors import match_to_labels, summarise, KITTI_TO_COCO
    result = match_to_labels(detections, kitti_labels)   # TP / FP / FN per frame

Layouts (recognised from output shapes): ultralytics YOLOv5, YOLOv8/YOLO11, end-to-end
YOLOv10/YOLO26, YOLOX, YOLO-FastestV2, FastestDet, NanoDet, NanoDet-Plus, PP-PicoDet. Wide
images are tiled; the tiles of one image run as one batch (fixed batch-1 models are
rewritten to take one when their graph allows). ``merge_cyclists`` joins a person riding a
bicycle into one ``cyclist`` detection.
"""

from lidarcam.detectors.cyclists import ROAD_CLASSES, merge_cyclists, road_class_names
from lidarcam.detectors.detection import Detection, detections_from_arrays, detections_to_arrays
from lidarcam.detectors.evaluate import KITTI_TO_COCO, MatchResult, match_to_labels, summarise
from lidarcam.detectors.labels import coco_names, label_detections, read_names_file
from lidarcam.detectors.layouts import LAYOUTS, Layout, identify_layout
from lidarcam.detectors.preprocess import PreprocessSpec
from lidarcam.detectors.runtime import (
    DEFAULT_MODEL,
    Detector,
    DetectorSettings,
    load_detector,
    resolve_model_path,
)
from lidarcam.detectors.tiling import TileSettings, plan_tiles

__all__ = [
    "DEFAULT_MODEL",
    "KITTI_TO_COCO",
    "LAYOUTS",
    "Detection",
    "Detector",
    "DetectorSettings",
    "Layout",
    "MatchResult",
    "PreprocessSpec",
    "ROAD_CLASSES",
    "TileSettings",
    "coco_names",
    "detections_from_arrays",
    "detections_to_arrays",
    "identify_layout",
    "label_detections",
    "load_detector",
    "match_to_labels",
    "merge_cyclists",
    "plan_tiles",
    "read_names_file",
    "resolve_model_path",
    "road_class_names",
    "summarise",
]
