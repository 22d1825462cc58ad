"""The tiles of one image in one run: fixed batch-1 models rewritten to take a batch (when
the rewritten graph gives the one-by-one outputs), else batch-1 runs on threads; the same
detections whichever way the tiles run."""

from __future__ import annotations

import numpy as np
import pytest

onnx = pytest.importorskip("onnx")
import onnxruntime as ort  # noqa: E402
from onnx import TensorProto, helper, numpy_helper  # noqa: E402
from onnx_models import bright_box_model, constant_model, count_session_runs, save_model  # noqa: E402

from lidarcam.detectors import load_detector  # noqa: E402
from lidarcam.detectors.batching import batch_matches_single, batch_rewrite  # noqa: E402
from lidarcam.errors import ConfigError  # noqa: E402


def wide_image():
    img = np.zeros((375, 1242, 3), dtype=np.uint8)
    img[150:250, 100:200] = 255
    img[60:90, 700:760] = 255
    return img


def test_fixed_batch_model_is_rewritten_and_runs_the_tiles_in_one_batch(tmp_path):
    path = bright_box_model(tmp_path / "b.onnx", batch=1)
    det = load_detector(path, names=["bright", "x"])
    assert det.batch_mode == "batch" and det.describe()["batch_mode"] == "batch"
    calls = count_session_runs(det)
    batched = det(wide_image())
    assert calls == [(3, 3, 320, 320)]
    one_by_one = load_detector(path, names=["bright", "x"], batch_mode="sequential")
    calls = count_session_runs(one_by_one)
    assert one_by_one(wide_image()) == batched and calls == [(1, 3, 320, 320)] * 3
    threaded = load_detector(path, names=["bright", "x"], batch_mode="concurrent")
    assert threaded(wide_image()) == batched
    with pytest.raises(ConfigError, match="batch_mode 'parallel'"):
        load_detector(path, batch_mode="parallel")


def test_model_that_cannot_take_a_batch_runs_tiles_on_threads(tmp_path):
    out = np.zeros((1, 84, 2100), dtype=np.float32)  # constant [1, ...] output: no batch axis
    out[0, :4, 0], out[0, 4, 0] = [100, 100, 50, 50], 0.9
    path = constant_model(tmp_path / "c.onnx", [out])
    det = load_detector(path)
    assert det.batch_mode == "concurrent"
    calls = count_session_runs(det)
    dets = det(wide_image())
    assert calls == [(1, 3, 320, 320)] * 3 and len(dets) >= 1
    assert load_detector(path, batch_mode="sequential")(wide_image()) == dets
    assert load_detector(path, batch_mode="batch").batch_mode == "sequential"  # not possible


def shuffle_model(path):
    """[1, 4, 2, 2] -> ShuffleNet-style reshapes with the batch folded into the channel
    count ([2, 2, 4]) and a literal batch of 1 ([1, -1, 2, 2]) -> [1, 4, 4] output."""
    x = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 4, 2, 2])
    y = helper.make_tensor_value_info("y", TensorProto.FLOAT, [1, 4, 4])
    inits = [
        numpy_helper.from_array(np.array([2, 2, 4], np.int64), "fold"),
        numpy_helper.from_array(np.array([1, -1, 2, 2], np.int64), "unfold"),
        numpy_helper.from_array(np.array([1, 4, -1], np.int64), "flat"),
    ]
    nodes = [
        helper.make_node("Reshape", ["images", "fold"], ["a"]),
        helper.make_node("Transpose", ["a"], ["b"], perm=[1, 0, 2]),
        helper.make_node("Reshape", ["b", "unfold"], ["c"]),
        helper.make_node("Reshape", ["c", "flat"], ["y"]),
    ]
    return save_model(path, nodes, [x], [y], inits)


def test_batch_rewrite_of_reshapes_and_its_check(tmp_path):
    path = shuffle_model(tmp_path / "s.onnx")
    rewritten = batch_rewrite(path.read_bytes())
    model = onnx.load_from_string(rewritten)
    assert model.graph.input[0].type.tensor_type.shape.dim[0].dim_param == "batch"
    targets = {i.name: numpy_helper.to_array(i).tolist() for i in model.graph.initializer}
    assert targets == {"fold": [-1, 2, 4], "unfold": [0, -1, 2, 2], "flat": [0, 4, -1]}
    single = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    batched = ort.InferenceSession(rewritten, providers=["CPUExecutionProvider"])
    probe = np.random.default_rng(1).normal(size=(2, 4, 2, 2)).astype(np.float32)
    # the transpose across the folded batch mixes the images: the check must refuse it
    assert not batch_matches_single(batched, single, "images", probe)
    assert batch_rewrite(bright_box_model(tmp_path / "d.onnx").read_bytes()) is None  # dynamic
