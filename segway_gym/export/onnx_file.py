"""An :class:`~segway_gym.export.policy.ExportedPolicy` as an ONNX graph, and ONNX policies run by onnxruntime.

The graph takes ``obs`` (float32, shape (n, obs)) and gives ``action`` (float32,
(n, act)), through the same steps as the numpy forward pass: the observation
normalisation, the layers, SB3's post-processing. A recurrent policy's graph, and
a filtered one's (its Kalman filter in front of the network), also takes
``state_in`` (n, state) and gives ``state_out``: the state goes in and out, so the
graph stays a pure function. The policy's metadata (its task
and origin) travels in the model's ``metadata_props`` under ``segway_gym``.
Needs the ``export`` extra (onnx, onnxruntime).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from segway_gym.export.policy import ExportedPolicy, ExportError

METADATA_KEY = "segway_gym"
OPSET = 17


def write_onnx(policy: ExportedPolicy, path: str | Path) -> Path:
    """Write ``policy`` as an ONNX model (built node by node with onnx.helper; checked by onnx.checker)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    path = Path(path)
    arrays, meta = policy.arrays, policy.metadata
    initializers, nodes = [], []

    def constant(name, value, dtype=np.float32):
        initializers.append(numpy_helper.from_array(np.asarray(value, dtype=dtype), name))
        return name

    def node(op, inputs, **attributes):
        output = f"{op.lower()}_{len(nodes)}"
        nodes.append(helper.make_node(op, inputs, [output], **attributes))
        return output

    reading = "obs"
    if policy.filter is not None:
        reading, estimate = _filter_update(node, constant, policy)
    x = node("Sub", [reading, constant("obs_offset", arrays["obs_offset"])])
    x = node("Div", [x, constant("obs_scale", arrays["obs_scale"])])
    if meta.get("obs_clip") is not None:
        clip = float(meta["obs_clip"])
        x = node("Clip", [x, constant("obs_clip_min", -clip), constant("obs_clip_max", clip)])
    states = []
    for index, ((op, weights), slices) in enumerate(zip(policy.layers, policy.state_slices, strict=True)):
        name = op["op"]
        if name == "lstm":
            x, hidden, cell = _lstm(node, constant, x, weights, slices, index)
            states += [hidden, cell]
        elif name == "linear":
            weight, bias = weights
            inputs = [x, constant(f"layer{index}_weight_t", weight.T)]
            x = node("MatMul", inputs)
            if bias is not None:
                x = node("Add", [x, constant(f"layer{index}_bias", bias)])
        elif name == "tanh":
            x = node("Tanh", [x])
        elif name == "relu":
            x = node("Relu", [x])
        elif name == "leaky_relu":
            x = node("LeakyRelu", [x], alpha=float(op["slope"]))
        elif name == "hardtanh":
            x = node("Clip", [x, constant(f"layer{index}_min", op["min"]), constant(f"layer{index}_max", op["max"])])
        elif name == "softsign":
            x = node("Softsign", [x])
    low, high = arrays["action_low"], arrays["action_high"]
    if meta["postprocess"] == "clip":
        x = node("Max", [x, constant("action_low", low)])
        x = node("Min", [x, constant("action_high", high)])
    else:
        if meta["postprocess"] == "tanh_rescale":
            x = node("Tanh", [x])
        # low + 0.5 (x + 1)(high - low) = x * half_range + middle
        x = node("Mul", [x, constant("action_half_range", 0.5 * (high - low))])
        x = node("Add", [x, constant("action_middle", 0.5 * (high + low))])
    if policy.residual is not None:
        x = _residual(node, constant, policy, estimate, x)
    if policy.filter is not None:
        states += _filter_predict(node, constant, policy, estimate, x)
    nodes.append(helper.make_node("Identity", [x], ["action"]))
    inputs = [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", policy.observation_size])]
    outputs = [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["batch", policy.action_size])]
    if states:
        nodes.append(helper.make_node("Concat", states, ["state_out"], axis=1))
        inputs.append(helper.make_tensor_value_info("state_in", TensorProto.FLOAT, ["batch", policy.state_size]))
        outputs.append(helper.make_tensor_value_info("state_out", TensorProto.FLOAT, ["batch", policy.state_size]))
    graph = helper.make_graph(nodes, "segway_policy", inputs, outputs, initializers)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="segway-gym")
    model.ir_version = 8  # what every onnxruntime since 1.10 reads
    helper.set_model_props(model, {METADATA_KEY: json.dumps(meta, sort_keys=True)})
    onnx.checker.check_model(model, full_check=True)
    path.write_bytes(model.SerializeToString())
    return path


def _columns(node, constant, tensor, start, stop, name):
    """Columns start:stop of a (n, m) tensor."""
    return node("Slice", [tensor, constant(f"{name}_start", [start], np.int64),
                          constant(f"{name}_stop", [stop], np.int64), constant(f"{name}_axis", [1], np.int64)])


def _as_double(node, tensor):
    return node("Cast", [tensor], to=11)  # TensorProto.DOUBLE: the filter runs in float64, as numpy's does


def _as_float(node, tensor):
    return node("Cast", [tensor], to=1)  # TensorProto.FLOAT


def _filter_update(node, constant, policy):
    """A filtered policy's first half (:func:`segway_gym.sim.filtering.update`): the observation with its four
    readings replaced by the estimate, and the estimate (float64); a start's prior where the state's begun flag is
    0. The filter runs in float64, as numpy's does: lqg's gains magnify a float32 estimate's rounding."""
    f, (estimate_slice, _, begun_column) = policy.filter, policy.filter_slices
    double = np.float64
    estimate = _as_double(node, _columns(node, constant, "state_in", estimate_slice.start, estimate_slice.stop,
                                         "filter_estimate"))
    begun = _as_double(node, _columns(node, constant, "state_in", begun_column, begun_column + 1, "filter_begun"))
    reading = _as_double(node, _columns(node, constant, "obs", 0, 4, "filter_reading"))
    innovation = node("Sub", [reading, node("MatMul", [estimate, constant("filter_c_t", f["c"].T, double)])])
    steady = node("Add", [estimate, node("MatMul", [innovation, constant("filter_gain_t", f["gain"].T, double)])])
    first = node("MatMul", [reading, constant("filter_start_gain_t", f["start_gain"].T, double)])
    estimate = node("Add", [first, node("Mul", [begun, node("Sub", [steady, first])])])  # begun is 0 or 1
    read = _as_float(node, _columns(node, constant, estimate, 0, 4, "filter_read"))
    if policy.observation_size > 4:
        rest = _columns(node, constant, "obs", 4, policy.observation_size, "filter_rest")
        read = node("Concat", [read, rest], axis=1)
    return read, estimate


def _residual(node, constant, policy, estimate, action):
    """A residual policy's action: lqg's on the estimate (less the bias) and the actions in flight, plus the scaled
    network action, clipped to [-1, 1]; in float64 like the filter."""
    gain, scale = policy.residual
    (_, flight_slice, _), size, double = policy.filter_slices, len(policy.filter["a"]), np.float64
    feedback = _columns(node, constant, estimate, 0, size - 1, "residual_estimate")
    if flight_slice.stop > flight_slice.start:
        feedback = node("Concat", [feedback, _as_double(node, _columns(
            node, constant, "state_in", flight_slice.start, flight_slice.stop, "residual_in_flight"))], axis=1)
    lqg = node("MatMul", [feedback, constant("residual_negative_gain", -gain[:, None], double)])
    residual = _as_double(node, node("Clip", [action, constant("residual_min", -1.0), constant("residual_max", 1.0)]))
    action = node("Add", [lqg, node("Mul", [residual, constant("residual_scale", scale, double)])])
    action = node("Clip", [action, constant("residual_action_min", -1.0, double),
                           constant("residual_action_max", 1.0, double)])
    return _as_float(node, action)


def _filter_predict(node, constant, policy, estimate, action):
    """A filtered policy's second half (:func:`~segway_gym.sim.filtering.shift`,
    :func:`~segway_gym.sim.filtering.predict`): the estimate carried through the command the motor gets, the
    actions in flight and the begun flag, as the state's last columns (float32 again)."""
    f, (_, flight_slice, begun_column) = policy.filter, policy.filter_slices
    commanded = node("Clip", [action, constant("filter_action_min", -1.0), constant("filter_action_max", 1.0)])
    delay = flight_slice.stop - flight_slice.start
    in_flight = []
    command = commanded
    if delay:
        command = _columns(node, constant, "state_in", flight_slice.stop - 1, flight_slice.stop, "filter_oldest")
        in_flight = [commanded] if delay == 1 else [node("Concat", [commanded, _columns(
            node, constant, "state_in", flight_slice.start, flight_slice.stop - 1, "filter_kept")], axis=1)]
    estimate = node("Add", [node("MatMul", [estimate, constant("filter_a_t", f["a"].T, np.float64)]),
                            node("Mul", [_as_double(node, command), constant("filter_b", f["b"][None, :],
                                                                              np.float64)])])
    begun = _columns(node, constant, "state_in", begun_column, begun_column + 1, "filter_was_begun")
    begun = node("Add", [node("Mul", [begun, constant("filter_zero", 0.0)]), constant("filter_one", 1.0)])
    return [_as_float(node, estimate), *in_flight, begun]


def _lstm(node, constant, x, weights, slices, index):
    """One LSTM layer in ONNX operators: its hidden and cell state sliced out of ``state_in``, torch's gates
    (input, forget, cell, output); returns (output, new hidden, new cell)."""
    weight_ih, weight_hh, bias = weights
    size = weight_hh.shape[1]

    def columns(tensor, start, stop, name):
        return _columns(node, constant, tensor, start, stop, name)

    hidden = columns("state_in", slices[0].start, slices[0].stop, f"layer{index}_hidden")
    cell = columns("state_in", slices[1].start, slices[1].stop, f"layer{index}_cell")
    gates = node("Add", [node("MatMul", [x, constant(f"layer{index}_weight_ih_t", weight_ih.T)]),
                         node("MatMul", [hidden, constant(f"layer{index}_weight_hh_t", weight_hh.T)])])
    gates = node("Add", [gates, constant(f"layer{index}_bias", bias)])
    gate = [columns(gates, k * size, (k + 1) * size, f"layer{index}_gate{k}") for k in range(4)]
    cell = node("Add", [node("Mul", [node("Sigmoid", [gate[1]]), cell]),
                        node("Mul", [node("Sigmoid", [gate[0]]), node("Tanh", [gate[2]])])])
    hidden = node("Mul", [node("Sigmoid", [gate[3]]), node("Tanh", [cell])])
    return hidden, hidden, cell


class OnnxPolicy:
    """An ONNX policy file run by onnxruntime, as a batch policy (observations (n, obs) -> actions (n, act)).

    ONNX files hold a graph of operators, not code; onnxruntime runs only its own
    operators. ``metadata`` is the exporting policy's (its task), where the file has it.
    """

    def __init__(self, path: str | Path):
        try:
            import onnxruntime
        except ImportError:
            raise ExportError("running .onnx policies needs onnxruntime: pip install 'segway-gym[export]'") from None
        path = Path(path)
        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = 1  # one observation per call: threads only cost
        options.inter_op_num_threads = 1
        try:
            self.session = onnxruntime.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        except Exception as error:  # onnxruntime raises its own kinds for a damaged file
            raise ExportError(f"{path}: not a readable ONNX model ({type(error).__name__})") from None
        inputs, outputs = self.session.get_inputs(), self.session.get_outputs()
        if len(inputs) not in (1, 2) or len(outputs) < len(inputs) or any(
                len(entry.shape) != 2 or not isinstance(entry.shape[1], int) for entry in inputs):
            raise ExportError(f"{path}: a policy takes one (n, obs) input (and a recurrent one its (n, state)) and "
                              f"gives (n, act) actions (and the next state)")
        self.input_name, self.output_name = inputs[0].name, outputs[0].name
        self.observation_size = int(inputs[0].shape[1])
        self.state_size = int(inputs[1].shape[1]) if len(inputs) == 2 else 0
        if self.state_size:
            self.state_names = inputs[1].name, outputs[1].name
        width = outputs[0].shape[-1] if len(outputs[0].shape) == 2 else None
        self.action_size = int(width) if isinstance(width, int) else 1  # exports give (n, act); old ones 1 motor
        props = self.session.get_modelmeta().custom_metadata_map
        try:
            self.metadata = json.loads(props[METADATA_KEY]) if METADATA_KEY in props else {}
        except ValueError:
            raise ExportError(f"{path}: its {METADATA_KEY} metadata is not JSON") from None

    def __call__(self, observation) -> np.ndarray:
        if self.state_size:
            raise ExportError("a recurrent policy acts on its state too: call step(observation, state), or load "
                              "it with segway_gym.export.load_policy, which keeps the state per episode")
        obs = np.asarray(observation, dtype=np.float32)[:, :self.observation_size]
        return self.session.run([self.output_name], {self.input_name: np.ascontiguousarray(obs)})[0]

    def initial_state(self, num_envs: int) -> np.ndarray:
        """A recurrent policy's state at ``num_envs`` episodes' start: zeros (n, state_size)."""
        return np.zeros((num_envs, self.state_size), dtype=np.float32)

    def step(self, observation, state) -> tuple[np.ndarray, np.ndarray]:
        """``(actions, next state)`` of a recurrent policy for observations (n, >= obs) and their state (n, state)."""
        obs = np.ascontiguousarray(np.asarray(observation, dtype=np.float32)[:, :self.observation_size])
        state_in, state_out = self.state_names
        actions, state = self.session.run([self.output_name, state_out],
                                          {self.input_name: obs, state_in: np.ascontiguousarray(state, np.float32)})
        return actions, state
