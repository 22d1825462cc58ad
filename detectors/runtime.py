"""ONNX detector runtime: load a model, recognise its layout, run it (tiled) on BGR images."""

from __future__ import annotations

import ast
import logging
import os
from collections.abc import Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from lidarcam.detectors.batching import without_initializer_inputs
from lidarcam.detectors.cyclists import merge_cyclists, road_class_names
from lidarcam.detectors.detection import Detection, detections_from_arrays
from lidarcam.detectors.labels import MODELS_DIR, class_ids_for, resolve_names
from lidarcam.detectors.layouts import Layout, identify_layout
from lidarcam.detectors.nms import batched_nms, nms
from lidarcam.detectors.preprocess import check_image, preprocess
from lidarcam.detectors.tiling import TileSettings, merge_tiles, needs_tiling, plan_tiles
from lidarcam.errors import ConfigError, DataError

log = logging.getLogger(__name__)

# YOLOX-Nano 416, tiled: the best recall and precision of the permissive models on the 18
# labelled KITTI frames, and the fastest but FastestDet (scripts/bench_detectors.py).
DEFAULT_MODEL = MODELS_DIR / "yolox_nano_416.onnx"
# Score threshold when none is given, per family: the best F1 (recall/precision) over the
# tiled runs on the labelled KITTI frames (scripts/bench_detectors.py --sweep); 0.3 else.
DEFAULT_CONF = {
    "nanodet": 0.45,
    "nanodet-plus": 0.45,
    "yolox": 0.55,
    "picodet": 0.45,
    "fastestdet": 0.75,
    "yolo-fastestv2": 0.4,
}
FALLBACK_CONF = 0.3
DEFAULT_INPUT_SIZE = 640  # for models with a dynamic input size and no ``imgsz`` metadata
_DTYPES = {"tensor(float)": np.float32, "tensor(float16)": np.float16}


@dataclass(frozen=True)
class DetectorSettings:
    """Run-time settings of a :class:`Detector` (defaults in one place).

    Attributes:
        conf: minimum score of a detection, in [0, 1].
        iou: class-wise NMS IoU threshold, in (0, 1].
        agnostic_iou: after class-wise NMS, a box overlapping a higher-scoring box of ANY
            class by more than this IoU is dropped (one object reported as car and truck);
            None = off.
        classes: class ids kept (None = all).
        tile: tiling settings (:class:`TileSettings`).
        max_detections: detections kept per image, best first.
        max_candidates: candidates per crop entering NMS, best first.
        threads: onnxruntime intra-op threads (0 = all cores of this machine).
        cyclists: merge a person riding a bicycle into one ``cyclist`` detection.
    """

    conf: float = 0.3
    iou: float = 0.5
    agnostic_iou: float | None = 0.7
    classes: frozenset[int] | None = None
    tile: TileSettings = field(default_factory=TileSettings)
    max_detections: int = 300
    max_candidates: int = 3000
    threads: int = 0
    cyclists: bool = False

    def __post_init__(self):
        if not 0.0 <= self.conf <= 1.0:
            raise ConfigError(f"conf {self.conf}: expected a score in [0, 1]")
        if not 0.0 < self.iou <= 1.0:
            raise ConfigError(f"iou {self.iou}: expected an IoU threshold in (0, 1]")
        if self.agnostic_iou is not None and not 0.0 < self.agnostic_iou <= 1.0:
            raise ConfigError(f"agnostic_iou {self.agnostic_iou}: expected None or (0, 1]")
        if self.max_detections < 1 or self.max_candidates < 1 or self.threads < 0:
            raise ConfigError(
                "max_detections and max_candidates must be >= 1 and threads >= 0; got "
                f"{self.max_detections}, {self.max_candidates}, {self.threads}"
            )


def _session(path: Path, threads: int, source: str | bytes | None = None, quiet: bool = False):
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.intra_op_num_threads = threads or os.cpu_count() or 1
    options.inter_op_num_threads = 1
    options.log_severity_level = 4 if quiet else 3  # no initializer/shape warnings of the file
    # No busy-waiting between operators: on a shared 2-core machine spinning threads fight
    # the other processes (measured: 2 threads with spinning 830 ms/frame under load, 265 ms
    # without; the same CPU time when idle).
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    try:
        source = source or without_initializer_inputs(path) or str(path)
        return ort.InferenceSession(source, options, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own pybind exception types
        first = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else type(exc).__name__
        raise DataError(f"{path}: not a loadable ONNX model ({first})") from None


BATCH_MODES = ("batch", "concurrent", "sequential")


def _batchable_session(session, path: Path, spec, input_hw, threads: int):
    """A session of the model rewritten to take a batch (see
    :mod:`lidarcam.detectors.batching`) when its input has a fixed batch of 1 and the
    rewritten graph gives the same outputs as one-by-one runs; else None."""
    if _dim(spec.shape[0]) != 1:
        return None
    from lidarcam.detectors.batching import batch_matches_single, batch_rewrite

    try:
        source = without_initializer_inputs(path) or path.read_bytes()
        rewritten = batch_rewrite(source)
    except Exception as exc:  # a graph the onnx package cannot parse: keep the original
        log.debug("%s: no batch rewrite (%s)", path, exc)
        return None
    if rewritten is None:
        return None
    try:
        batched = _session(path, threads, rewritten, quiet=True)  # a failed probe: no log
    except DataError:
        return None
    probe = np.random.default_rng(0).uniform(-2.0, 2.0, (2, 3, *input_hw))
    if not batch_matches_single(batched, session, spec.name, probe.astype(_DTYPES[spec.type])):
        log.info("%s: the batch-rewritten graph differs from one-by-one runs: not used", path)
        return None
    return batched


def _dim(value) -> int | None:
    return value if isinstance(value, int) and value > 0 else None


def _image_input(session, path: Path):
    inputs = session.get_inputs()
    images = [i for i in inputs if len(i.shape) == 4 and _dim(i.shape[1]) in (3, None)]
    seen = ", ".join(f"{i.name} {i.shape} {i.type}" for i in inputs)
    if len(images) != 1 or len(inputs) != 1:
        raise DataError(
            f"{path}: no single image input (inputs: {seen}); expected one NCHW input "
            "[N, 3, H, W] of float32 or float16"
        )
    if images[0].type not in _DTYPES:
        raise DataError(
            f"{path}: image input {images[0].name} has type {images[0].type}; "
            "expected tensor(float) or tensor(float16)"
        )
    return images[0]


def _input_hw(spec, metadata: dict, input_size, path: Path) -> tuple[int, int]:
    h, w = _dim(spec.shape[2]), _dim(spec.shape[3])
    if h and w:
        if input_size is not None and tuple(_as_hw(input_size)) != (h, w):
            raise ConfigError(
                f"{path}: input_size {input_size} given but the model's input is fixed at {h}x{w}"
            )
        return h, w
    if input_size is not None:
        return _as_hw(input_size)
    if "imgsz" in metadata:
        try:
            return _as_hw(ast.literal_eval(metadata["imgsz"]))
        except (ValueError, SyntaxError, ConfigError):
            log.warning("%s: unreadable imgsz metadata %r", path, metadata["imgsz"])
    return DEFAULT_INPUT_SIZE, DEFAULT_INPUT_SIZE


def _as_hw(size) -> tuple[int, int]:
    hw = [size, size] if isinstance(size, int) else list(size)
    if len(hw) != 2 or any(not isinstance(v, int) or v < 32 for v in hw):
        raise ConfigError(f"input size {size!r}: expected an int or (height, width), each >= 32")
    return int(hw[0]), int(hw[1])


class Detector:
    """A loaded ONNX detector; call it on a BGR uint8 image to get :class:`Detection` s.

    Attributes:
        path: the model file.
        layout: the recognised :class:`Layout` (family, classes, pre-processing).
        names: class names, indexed by class id.
        input_hw: network input (H, W) in pixels.
        settings: the :class:`DetectorSettings` in use.
    """

    def __init__(
        self, session, path: Path, layout: Layout, names, input_spec, input_hw, settings, mode=None
    ):
        self.session = session
        self.path = path
        self.layout = layout
        self.names = tuple(names)
        self.input_hw = input_hw
        self.settings = settings
        self._input_name = input_spec.name
        self._dtype = _DTYPES[input_spec.type]
        self._batch = _dim(input_spec.shape[0])  # None = dynamic batch
        # how the crops of one image run: one batch, batch-1 runs on threads, one by one
        self.batch_mode = mode or ("batch" if self._batch is None else "sequential")
        self._pool = None

    def __repr__(self) -> str:
        return (
            f"Detector({self.path.name}, layout={self.layout.name}, input={self.input_hw}, "
            f"classes={len(self.names)}, conf={self.settings.conf}, tile={self.settings.tile.mode})"
        )

    def describe(self) -> dict:
        """Serialisable description for reports (model, layout, input, settings)."""
        s = self.settings
        return {
            "model": str(self.path),
            "layout": self.layout.name,
            "input_hw": list(self.input_hw),
            "input_dtype": np.dtype(self._dtype).name,
            "batch": self._batch or "dynamic",
            "batch_mode": self.batch_mode,
            "num_classes": len(self.names),
            "conf": s.conf,
            "iou": s.iou,
            "agnostic_iou": s.agnostic_iou,
            "cyclists": s.cyclists,
            "classes": None if s.classes is None else sorted(self.names[c] for c in s.classes),
            "tile": {
                "mode": s.tile.mode,
                "overlap": s.tile.overlap,
                "full_image": s.tile.full_image,
                "aspect_threshold": s.tile.aspect_threshold,
                "max_tiles": s.tile.max_tiles,
            },
        }

    def crops_for(self, image_wh: tuple[int, int]):
        """The tiles this detector would run for an image of ``(width, height)``."""
        model_wh = (self.input_hw[1], self.input_hw[0])
        if needs_tiling(image_wh, model_wh, self.settings.tile):
            return plan_tiles(image_wh, model_wh, self.settings.tile)
        return []

    def run_tensors(self, batch_nchw: np.ndarray) -> list[list[np.ndarray]]:
        """Run pre-processed (B, 3, H, W) inputs; per image, the outputs without batch dim.

        ``batch_mode`` ``batch``: one run (a static batch > 1 in chunks, zero-padded);
        ``concurrent``: batch-1 runs on a thread pool (onnxruntime releases the GIL);
        ``sequential``: one run per image.
        """
        batch_nchw = batch_nchw.astype(self._dtype, copy=False)
        if self.batch_mode == "concurrent" and len(batch_nchw) > 1:
            if self._pool is None:
                self._pool = ThreadPoolExecutor(max_workers=os.cpu_count() or 1)
            feeds = [{self._input_name: batch_nchw[b : b + 1]} for b in range(len(batch_nchw))]
            runs = self._pool.map(lambda feed: self.session.run(None, feed), feeds)
            return [[o[0] if o.ndim >= 3 else o for o in outputs] for outputs in runs]
        per_image = []
        if self.batch_mode == "sequential":
            step = 1 if self._batch is None else self._batch
        else:
            step = len(batch_nchw) if self._batch is None else self._batch
        for start in range(0, len(batch_nchw), step):
            chunk = batch_nchw[start : start + step]
            n = len(chunk)
            if n < step:  # a static batch larger than what is left: pad with zeros
                pad = np.zeros((step - n, *chunk.shape[1:]), dtype=chunk.dtype)
                chunk = np.concatenate([chunk, pad])
            outputs = self.session.run(None, {self._input_name: chunk})
            if step > 1 and any(o.ndim < 3 or o.shape[0] != step for o in outputs):
                raise DataError(
                    f"{self.path}: batch of {step} inputs but outputs "
                    f"{[list(o.shape) for o in outputs]} have no batch dimension"
                )
            for b in range(n):
                per_image.append([o[b] if o.ndim >= 3 else o for o in outputs])
        return per_image

    def detect_arrays(self, image_bgr: np.ndarray, source: str = "image"):
        """(boxes_xyxy (N, 4) float64 image pixels, scores (N,), class_ids (N,)), best first."""
        image_bgr = check_image(image_bgr, source)
        h, w = image_bgr.shape[:2]
        tiles = self.crops_for((w, h))
        crops = (
            [(image_bgr, (0.0, 0.0))]
            if not tiles
            else [(image_bgr[t.y0 : t.y1, t.x0 : t.x1], (float(t.x0), float(t.y0))) for t in tiles]
        )
        tensors, maps = zip(
            *(preprocess(c, self.input_hw, self.layout.preprocess, origin) for c, origin in crops)
        )
        s = self.settings
        boxes, scores, classes, tile_index = [], [], [], []
        for k, outputs in enumerate(self.run_tensors(np.stack(tensors))):
            b, sc, cl = self.layout.decode(outputs, s.conf)
            if s.classes is not None:
                keep = np.isin(cl, list(s.classes))
                b, sc, cl = b[keep], sc[keep], cl[keep]
            if len(sc) > s.max_candidates:
                top = np.argsort(-sc, kind="stable")[: s.max_candidates]
                b, sc, cl = b[top], sc[top], cl[top]
            boxes.append(maps[k].boxes_to_image(b))
            scores.append(sc.astype(np.float64))
            classes.append(cl)
            tile_index.append(np.full(len(sc), k))
        boxes, scores = np.concatenate(boxes), np.concatenate(scores)
        classes, tile_index = np.concatenate(classes), np.concatenate(tile_index)
        boxes[:, [0, 2]] = boxes[:, [0, 2]].clip(0, w)
        boxes[:, [1, 3]] = boxes[:, [1, 3]].clip(0, h)
        if tiles:
            boxes, scores, classes = merge_tiles(
                boxes, scores, classes, tile_index, tiles, (w, h), s.iou, s.tile
            )
        elif self.layout.needs_nms:
            keep = batched_nms(boxes, scores, classes, s.iou)
            boxes, scores, classes = boxes[keep], scores[keep], classes[keep]
        else:
            order = np.argsort(-scores, kind="stable")
            boxes, scores, classes = boxes[order], scores[order], classes[order]
        if s.agnostic_iou is not None and len(scores) > 1:
            keep = np.sort(nms(boxes, scores, s.agnostic_iou))  # inputs are sorted by score
            boxes, scores, classes = boxes[keep], scores[keep], classes[keep]
        n = s.max_detections
        return boxes[:n], scores[:n], classes[:n]

    def __call__(self, image_bgr: np.ndarray, source: str = "image") -> list[Detection]:
        """Detections in ``image_bgr`` ((H, W, 3) uint8 BGR), best first, boxes in its pixels."""
        detections = detections_from_arrays(*self.detect_arrays(image_bgr, source), self.names)
        return merge_cyclists(detections) if self.settings.cyclists else detections


def _class_filter(classes, names):
    """``"all"`` -> None; ``"road"`` -> the road-scene classes among ``names`` (all when the
    model has none); else unchanged."""
    if isinstance(classes, str) and classes.lower() in ("all", "road"):
        if classes.lower() == "all":
            return None
        road = road_class_names(names)
        if not road:
            log.warning("no road-scene classes among the model's names: keeping all classes")
        return road or None
    return classes


def resolve_model_path(model: str | os.PathLike) -> Path:
    """``"default"``, a bundled model's stem (``"nanodet_m_320"``) or a file path."""
    if str(model) == "default":
        return DEFAULT_MODEL
    path = Path(model).expanduser()
    if not path.exists() and not path.suffix and (MODELS_DIR / f"{model}.onnx").is_file():
        return MODELS_DIR / f"{model}.onnx"
    if not path.is_file():
        raise DataError(f"{path}: model file not found (give an .onnx path or 'default')")
    return path


def _tile_settings(tile) -> TileSettings:
    if isinstance(tile, TileSettings):
        return tile
    if tile is True or tile is None:
        return TileSettings(mode="on" if tile else "auto")
    if tile is False:
        return TileSettings(mode="off")
    return TileSettings(mode=str(tile).lower())


def load_detector(
    model: str | os.PathLike = "default",
    layout: str = "auto",
    conf: float | None = None,
    iou: float = 0.5,
    classes: Iterable[int | str] | None = None,
    tile: str | bool | TileSettings = "auto",
    names: str | os.PathLike | Sequence[str] | None = None,
    input_size: int | tuple[int, int] | None = None,
    threads: int = 0,
    agnostic_iou: float | None = 0.7,
    batch_mode: str = "auto",
    cyclists: bool = False,
) -> Detector:
    """Load an ONNX detector for CPU inference.

    Args:
        model: ``"default"`` (the bundled YOLOX-Nano), a bundled model's name, or a path to
            an ``.onnx`` file (ultralytics YOLOv5/v8/11/v10/26 export, YOLOX, YOLO-FastestV2,
            FastestDet, NanoDet, PP-PicoDet).
        layout: ``"auto"`` (recognise from the output shapes) or a name of
            :data:`lidarcam.detectors.layouts.LAYOUTS` to force.
        conf: minimum detection score; None = the family's default (:data:`DEFAULT_CONF`,
            e.g. 0.55 for YOLOX, 0.45 for NanoDet; 0.3 for ultralytics models).
        iou: NMS IoU threshold (class-wise; also merges tiles).
        classes: keep only these classes (names or ids); None or ``"all"`` = all; ``"road"``
            = the road-scene classes (:data:`lidarcam.detectors.cyclists.ROAD_CLASSES` and
            any class named like a cone).
        tile: ``"auto"`` (tile images whose aspect ratio is far from the model's), ``"on"``,
            ``"off"`` (or True/False), or a :class:`TileSettings`.
        names: class names (a sequence, or a ``.names``/``.txt``/YAML file); default from the
            model metadata, ``<model>.names`` beside it, or COCO for 80-class models.
        input_size: network input for models with a dynamic input size (default: the
            ultralytics ``imgsz`` metadata, else 640).
        threads: onnxruntime intra-op threads (0 = all cores).
        agnostic_iou: drop a box overlapping a better box of another class above this IoU
            (None = keep).
        batch_mode: how the tiles of one image run: ``"auto"`` (one batch when the model
            has a batch axis or can be given one, checked against one-by-one runs; else
            batch-1 runs on a thread pool), or force ``"batch"`` (where possible),
            ``"concurrent"`` or ``"sequential"`` (one by one).
        cyclists: merge a person box over a bicycle box into one ``cyclist`` detection
            (:func:`lidarcam.detectors.cyclists.merge_cyclists`).

    Raises:
        DataError: the file is missing, not ONNX, has no image input or unknown outputs.
        ConfigError: a bad setting (threshold range, unknown layout/class, names count).
    """
    path = resolve_model_path(model)
    if batch_mode not in ("auto", *BATCH_MODES):
        raise ConfigError(f"batch_mode {batch_mode!r}: expected 'auto' or one of {BATCH_MODES}")
    settings = DetectorSettings(
        conf=FALLBACK_CONF if conf is None else conf,
        iou=iou,
        agnostic_iou=agnostic_iou,
        tile=_tile_settings(tile),
        threads=threads,
        cyclists=cyclists,
    )
    session = _session(path, settings.threads)
    metadata = dict(session.get_modelmeta().custom_metadata_map)
    task = metadata.get("task", "detect")
    if task != "detect":
        raise DataError(f"{path}: model task is {task!r} (metadata); expected a 'detect' model")
    spec = _image_input(session, path)
    input_hw = _input_hw(spec, metadata, input_size, path)
    probe = np.zeros((_dim(spec.shape[0]) or 1, 3, *input_hw), dtype=_DTYPES[spec.type])
    try:
        outputs = session.run(None, {spec.name: probe})
    except Exception as exc:
        raise DataError(f"{path}: model failed on a {input_hw} input ({exc})") from None
    output_names = [o.name for o in session.get_outputs()]
    lay = identify_layout(
        [o.shape for o in outputs],
        input_hw,
        output_names,
        layout=layout,
        end2end_hint=metadata.get("end2end", "").lower() == "true",
        source=str(path),
    )
    num_classes = lay.num_classes
    if lay.name == "end2end":
        num_classes = 0  # not in the shape: take it from the names
    class_names = resolve_names(num_classes, names, metadata, path)
    if lay.name != "end2end" and "names" in metadata and len(class_names) != lay.num_classes:
        raise DataError(
            f"{path}: layout {lay.name} gives {lay.num_classes} classes but the metadata "
            f"names {len(class_names)}: not a plain detection model?"
        )
    if lay.name == "end2end":
        lay = replace(lay, num_classes=len(class_names))
    if conf is None:
        settings = replace(settings, conf=DEFAULT_CONF.get(lay.name, FALLBACK_CONF))
    settings = replace(
        settings, classes=class_ids_for(_class_filter(classes, class_names), class_names)
    )
    mode = batch_mode if batch_mode != "auto" else "batch"
    if mode == "batch" and _dim(spec.shape[0]) == 1:
        batched = _batchable_session(session, path, spec, input_hw, settings.threads)
        if batched is not None:
            session, spec = batched, _image_input(batched, path)
        else:
            mode = "concurrent" if batch_mode == "auto" else "sequential"
    log.info(
        "loaded %s: layout %s, input %s, %d classes, crops run: %s",
        path,
        lay.name,
        input_hw,
        len(class_names),
        mode,
    )
    return Detector(session, path, lay, class_names, spec, input_hw, settings, mode)
