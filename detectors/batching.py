"""ONNX graph preparation: weights out of the graph inputs, and making a fixed batch-1
detector take a batch (the tiles of one image in one run).

Many exports fix the batch dimension at 1 (the input ``[1, 3, H, W]`` and reshapes with a
literal 1 or a batch-folded channel count). :func:`batch_rewrite` renames the input's and
the outputs' batch dimension to ``"batch"`` and makes each constant ``Reshape`` target
batch-agnostic:

- a target with a ``-1`` and a leading 1 (``[1, -1, 40, 40]``, ``[1, 80, -1]``) gets a
  leading 0 ("copy the input's dimension 0", the batch);
- a target without ``-1`` (``[1, 2, 58, 40, 40]``, ShuffleNet's batch-folded
  ``[24, 2, 1936]``) gets a leading -1, so the batch scales the first dimension.

Whether that is right for a graph cannot be read off its ops in general (a reshape could
fold the batch into a non-leading axis), so :func:`batch_matches_single` runs the rewritten
model on a batch of two and compares with one-by-one runs of the original; the runtime uses
the rewritten model only when they agree. ``onnx`` is needed (imported lazily).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

BATCH_DIM = "batch"


STRIP_MAX_BYTES = 64 * 2**20


def without_initializer_inputs(path: Path) -> bytes | None:
    """The model with its weights removed from the graph inputs (old exports list them as
    inputs, which stops onnxruntime folding them: NanoDet-m 416 runs ~20 % slower), or None
    when nothing to strip, the file is large, or the optional ``onnx`` package is absent."""
    try:
        import onnx
    except ImportError:
        return None
    try:
        if path.stat().st_size > STRIP_MAX_BYTES:
            return None
        model = onnx.load(str(path))
    except Exception:  # not ONNX: let onnxruntime report it
        return None
    weights = {init.name for init in model.graph.initializer}
    inputs = [i for i in model.graph.input if i.name not in weights]
    if len(inputs) == len(model.graph.input):
        return None
    del model.graph.input[:]
    model.graph.input.extend(inputs)
    return model.SerializeToString()


def _constant_values(model):
    """name -> (tensor proto, owner) of initializers and Constant-node values."""
    out = {init.name: init for init in model.graph.initializer}
    for node in model.graph.node:
        if node.op_type == "Constant" and node.attribute and node.attribute[0].name == "value":
            out[node.output[0]] = node.attribute[0].t
    return out


def batch_rewrite(model_bytes: bytes) -> bytes | None:
    """The model with a symbolic batch dimension, or None when it has no fixed batch of 1
    (already dynamic, or not a single NCHW input) or ``onnx`` is not installed."""
    try:
        import onnx
        from onnx import numpy_helper
    except ImportError:
        return None
    model = onnx.load_from_string(model_bytes)
    weights = {init.name for init in model.graph.initializer}
    inputs = [i for i in model.graph.input if i.name not in weights]
    if len(inputs) != 1:
        return None
    dims = inputs[0].type.tensor_type.shape.dim
    if len(dims) != 4 or dims[0].dim_value != 1:
        return None
    dims[0].dim_param = BATCH_DIM
    for out in model.graph.output:
        out_dims = out.type.tensor_type.shape.dim
        if len(out_dims) >= 3 and out_dims[0].dim_value == 1:
            out_dims[0].dim_param = BATCH_DIM
    del model.graph.value_info[:]  # intermediate shapes were inferred for batch 1
    constants = _constant_values(model)
    uses: dict[str, int] = {}
    for node in model.graph.node:
        for name in node.input:
            uses[name] = uses.get(name, 0) + 1
    for k, node in enumerate(model.graph.node):
        if node.op_type != "Reshape" or node.input[1] not in constants:
            continue
        target = numpy_helper.to_array(constants[node.input[1]]).astype(np.int64).copy()
        if target.ndim != 1 or not len(target):
            continue
        if -1 in target:
            if target[0] != 1:
                continue
            target[0] = 0
        else:
            target[0] = -1
        name = f"{node.input[1]}__batch{k}" if uses[node.input[1]] > 1 else node.input[1]
        tensor = numpy_helper.from_array(target, name)
        if name == node.input[1] and node.input[1] in weights:
            for init in model.graph.initializer:
                if init.name == name:
                    init.CopyFrom(tensor)
        elif name == node.input[1]:  # a Constant node's value
            for other in model.graph.node:
                if other.op_type == "Constant" and other.output[0] == name:
                    other.attribute[0].t.CopyFrom(tensor)
        else:
            model.graph.initializer.append(tensor)
            node.input[1] = name
    return model.SerializeToString()


def batch_matches_single(batched_session, single_session, input_name, probe) -> bool:
    """Whether ``batched_session`` on the (2, 3, H, W) ``probe`` gives, per image, the
    outputs of ``single_session`` run one image at a time (relative tolerance 1e-3)."""
    try:
        batched = batched_session.run(None, {input_name: probe})
    except Exception as exc:  # onnxruntime's own exception types
        log.debug("batch of %d failed: %s", len(probe), str(exc).splitlines()[0][:200])
        return False
    singles = [single_session.run(None, {input_name: probe[b : b + 1]}) for b in range(len(probe))]
    for k, out in enumerate(batched):
        for b, single in enumerate(singles):
            ref = single[k]
            if out.ndim < 3 or out.shape[0] != len(probe) or out.shape[1:] != ref.shape[1:]:
                return False
            scale = max(1.0, float(np.abs(ref).max()))
            if not np.allclose(out[b], ref[0], rtol=1e-3, atol=1e-3 * scale):
                return False
    return True
