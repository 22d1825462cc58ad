"""Tiny ONNX models built with onnx.helper for the detector tests (onnxruntime runs them).

``constant_model``: outputs fixed arrays (checks decoding, thresholds, NMS, un-mapping);
``bright_box_model``: a YOLOv8-layout model whose one box is the bounding box of the
bright pixels of its input (checks pre-processing and tiling on real pixels).
"""

from __future__ import annotations

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OPSET = [helper.make_opsetid("", 13)]


def _cells(h, w, strides=(8, 16, 32)):
    return sum(-(-h // s) * -(-w // s) for s in strides)


def save_model(path, nodes, inputs, outputs, initializers=(), metadata=None):
    graph = helper.make_graph(nodes, "tiny", inputs, outputs, list(initializers))
    model = helper.make_model(graph, opset_imports=OPSET)
    model.ir_version = 8
    for k, v in (metadata or {}).items():
        entry = model.metadata_props.add()
        entry.key, entry.value = k, v
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def constant_model(
    path,
    outputs,
    input_hw=(320, 320),
    dtype=np.float32,
    metadata=None,
    names=None,
    input_shape=None,
):
    """Model whose outputs are the given arrays (+ 0 × mean(input), so the input is used)."""
    elem = TensorProto.FLOAT16 if dtype == np.float16 else TensorProto.FLOAT
    shape = input_shape or [1, 3, *input_hw]
    x = helper.make_tensor_value_info("images", elem, shape)
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["m"], keepdims=0),
        helper.make_node("Mul", ["m", "zero"], ["z"]),
    ]
    inits = [numpy_helper.from_array(np.zeros((), dtype=dtype), "zero")]
    outs = []
    for i, arr in enumerate(outputs):
        name = (names or [f"out{j}" for j in range(len(outputs))])[i]
        inits.append(numpy_helper.from_array(np.asarray(arr, dtype=dtype), f"c{i}"))
        nodes.append(helper.make_node("Add", [f"c{i}", "z"], [name]))
        outs.append(helper.make_tensor_value_info(name, elem, list(np.shape(arr))))
    return save_model(path, nodes, [x], outs, inits, metadata)


def bright_box_model(path, input_hw=(320, 320), num_classes=2, channel=0, batch="batch"):
    """YOLOv8-layout model: one box = bounding box of input pixels > 0.75 in ``channel``.

    Score 0.9 for class 0 when any pixel is bright, else 0. Dynamic batch by default.
    """
    H, W = input_hw
    n = _cells(H, W)
    x = helper.make_tensor_value_info("images", TensorProto.FLOAT, [batch, 3, H, W])
    c = 4 + num_classes
    i64 = lambda name, v: numpy_helper.from_array(np.asarray(v, dtype=np.int64), name)  # noqa: E731
    f32 = lambda name, v: numpy_helper.from_array(np.asarray(v, dtype=np.float32), name)  # noqa: E731
    inits = [
        i64("ch0", [channel]),
        i64("ch1", [channel + 1]),
        i64("ax1", [1]),
        i64("zero_i", [0]),
        i64("one_i", [1]),
        i64("tail", [c, n - 1]),
        f32("thr", 0.75),
        f32("half", 0.5),
        f32("score", 0.9),
        f32("zeros", np.zeros((1, c, n - 1))),
        f32("cls_rest", np.zeros((1, num_classes - 1))),
    ]
    nodes = [
        helper.make_node("Slice", ["images", "ch0", "ch1", "ax1"], ["chan"]),
        helper.make_node("Greater", ["chan", "thr"], ["maskb"]),
        helper.make_node("Cast", ["maskb"], ["mask"], to=TensorProto.FLOAT),
        helper.make_node("ReduceMax", ["mask"], ["cols"], axes=[1, 2], keepdims=0),  # B, W
        helper.make_node("ReduceMax", ["mask"], ["rows"], axes=[1, 3], keepdims=0),  # B, H
        helper.make_node("ReduceMax", ["mask"], ["any"], axes=[1, 2, 3], keepdims=0),
        helper.make_node("Unsqueeze", ["any", "ax1"], ["any1"]),
    ]
    for name, src in (("x", "cols"), ("y", "rows")):
        nodes += [
            helper.make_node("ArgMax", [src], [f"{name}1i"], axis=1, keepdims=1),
            helper.make_node(
                "ArgMax", [src], [f"{name}2i"], axis=1, keepdims=1, select_last_index=1
            ),
            helper.make_node("Cast", [f"{name}1i"], [f"{name}1"], to=TensorProto.FLOAT),
            helper.make_node("Cast", [f"{name}2i"], [f"{name}2m"], to=TensorProto.FLOAT),
            helper.make_node("Add", [f"{name}2m", "any1"], [f"{name}2"]),  # last index + 1
            helper.make_node("Add", [f"{name}1", f"{name}2"], [f"{name}s"]),
            helper.make_node("Mul", [f"{name}s", "half"], [f"c{name}"]),
            helper.make_node("Sub", [f"{name}2", f"{name}1"], [f"{name}len"]),
        ]
    nodes += [
        helper.make_node("Mul", ["any1", "score"], ["s0"]),
        helper.make_node("Shape", ["images"], ["shp"]),
        helper.make_node("Slice", ["shp", "zero_i", "one_i"], ["bdim"]),
        helper.make_node("Concat", ["bdim", "one_i"], ["rest_shape"], axis=0),
        helper.make_node("Expand", ["cls_rest", "rest_shape"], ["srest"]),
        helper.make_node("Concat", ["cx", "cy", "xlen", "ylen", "s0", "srest"], ["col"], axis=1),
        helper.make_node("Unsqueeze", ["col", "ax1"], ["colT"]),  # B, 1, c
        helper.make_node("Transpose", ["colT"], ["col3"], perm=[0, 2, 1]),  # B, c, 1
        helper.make_node("Concat", ["bdim", "tail"], ["zshape"], axis=0),
        helper.make_node("Expand", ["zeros", "zshape"], ["zrest"]),
        helper.make_node("Concat", ["col3", "zrest"], ["output0"], axis=2),
    ]
    out = helper.make_tensor_value_info("output0", TensorProto.FLOAT, [batch, c, n])
    return save_model(path, nodes, [x], [out], inits)


def count_session_runs(det) -> list:
    """Wrap the detector's ONNX session: the returned list gets each run's input shape."""
    calls = []
    real_run = det.session.run

    def counting_run(names, feeds):
        calls.append(next(iter(feeds.values())).shape)
        return real_run(names, feeds)

    det.session = type("S", (), {"run": staticmethod(counting_run)})()
    return calls
