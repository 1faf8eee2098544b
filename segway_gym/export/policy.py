"""A trained policy as plain arrays and JSON: what runs between the raw observation and the torque command.

An :class:`ExportedPolicy` is the deterministic policy of an SB3 model with
nothing of Python's pickle or torch left in it::

    action = post(net((obs - offset) / scale, clipped to +-clip))

- ``offset``, ``scale``, ``clip``: VecNormalize's running mean, sqrt(var + eps)
  and clip_obs, or a fixed scale (``ScaledObservation``), or 0 and 1;
- ``net``: :data:`OPS` in order (``linear`` layers, elementwise activations, and
  for a recurrent policy ``lstm`` layers, each with a state of its own);
- ``post``: SB3's own post-processing of ``predict``: for squashed policies (SAC)
  a tanh, then for SAC and TD3 the rescale from [-1, 1] to the action space,
  for PPO and A2C a clip to it.

A policy trained behind a Kalman filter (train.py's ``observation_filter: kalman``)
carries the filter too, designed for the task it was exported for: the arrays
``filter.a``, ``filter.b``, ``filter.c``, ``filter.gain``, ``filter.start_gain`` and
the metadata entry ``observation_filter``. Its state then ends with the filter's:
the estimate z, the actions still in flight and a flag that the episode has
begun (zeros at a start). Each step the readings, the first four columns of
``obs``, are replaced by the estimate (:func:`segway_gym.sim.filtering.update`),
the network acts, and the estimate is carried through the command the motor
gets (:func:`~segway_gym.sim.filtering.shift`, :func:`~segway_gym.sim.filtering.predict`).
A residual policy on lqg (``lqg_residual``) also carries ``filter.lqr_gain`` and
``observation_filter.residual_scale``: its action is lqg's, ``-lqr_gain ·
(estimate less the bias, actions in flight)``, plus the scale times the
network's, clipped to [-1, 1].

The ``.npz`` file holds the arrays and a ``metadata`` entry of JSON text (the
layers, the task it was trained on, where it came from); it loads with
``numpy.load(..., allow_pickle=False)``, so a crafted file cannot run code, and
:meth:`ExportedPolicy.load` checks every shape and value before the policy runs.

>>> import numpy as np
>>> policy = ExportedPolicy.from_layers(
...     [("linear", np.array([[2.0, 0.0, 0.0, 0.0]]), None), ("tanh",)],
...     offset=np.zeros(4), scale=np.ones(4), low=[-1.0], high=[1.0])
>>> policy(np.array([[0.1, 0.0, 0.0, 0.0]])).round(4)
array([[0.1974]], dtype=float32)
"""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from segway_gym.errors import ExportError
from segway_gym.sim import filtering

FORMAT = "segway-gym-policy"
VERSION = 1
OPS = ("linear", "tanh", "relu", "leaky_relu", "hardtanh", "softsign", "lstm")
"""What a network may be made of: each op runs in numpy here, in ONNX, and in the C export with only tanh (an
LSTM's sigmoid gates as (1 + tanh(x/2))/2)."""
POSTPROCESS = ("clip", "rescale", "tanh_rescale")
"""SB3's action post-processing: PPO/A2C clip to the action space, TD3 rescales its tanh output, SAC squashes
its mean with tanh and rescales."""


FILTER_ARRAYS = ("a", "b", "c", "gain", "start_gain")
RESIDUAL_ARRAY = "lqr_gain"
"""A residual policy on lqg's (train.py's ``lqg_residual``) array ``filter.lqr_gain``: lqg's feedback gain on the
estimate less the bias, then the actions in flight; the metadata's ``observation_filter.residual_scale`` scales the
network's action before it is added to lqg's."""
"""The arrays of a filtered policy's Kalman filter, each stored as ``filter.NAME`` (:mod:`segway_gym.sim.filtering`)."""
MAX_DELAY = 1000
"""The longest delay, in steps, a filtered policy's actions in flight may span."""
MAX_BYTES = 256 * 2**20
"""The most an exported policy's arrays may hold in all (the shipped ones hold 22 KB)."""


def check_arrays(path: Path) -> None:
    """What each array of a ``.npz`` says it is, checked against the bytes the file holds for it, before any is
    read: a header that claims more than is there (or more than :data:`MAX_BYTES`), objects (pickles) or a
    member that is not an array is a ValueError, so that no crafted header makes numpy allocate terabytes."""
    total = 0
    with zipfile.ZipFile(path) as archive:
        for info in archive.infolist():
            if not info.filename.endswith(".npy"):
                raise ValueError(f"{info.filename} is not an array")
            with archive.open(info) as member:
                version = np.lib.format.read_magic(member)
                if version == (1, 0):
                    shape, _, dtype = np.lib.format.read_array_header_1_0(member)
                elif version == (2, 0):
                    shape, _, dtype = np.lib.format.read_array_header_2_0(member)
                else:
                    raise ValueError(f"{info.filename}: .npy version {version} is not one numpy.savez writes")
                if dtype.hasobject:
                    raise ValueError(f"{info.filename} holds objects (pickles), which are refused")
                claimed = math.prod(shape) * dtype.itemsize
                held = info.file_size - member.tell()
            if claimed > held:
                raise ValueError(f"{info.filename} claims shape {shape} of {dtype} ({claimed:,} bytes) but holds "
                                 f"{held:,}")
            total += claimed
            if total > MAX_BYTES:
                raise ValueError(f"its arrays hold more than {MAX_BYTES:,} bytes, far more than a policy's")


class ExportedPolicy:
    """A deterministic policy as arrays: call it on a batch of observations (n, obs) to get actions (n, act).

    Build it with :meth:`from_layers` (or ``segway_gym.rl.export.from_sb3``), save it with :meth:`save` and
    read it back with :meth:`load`. ``metadata`` is JSON-able: ``env_id``, ``env_kwargs`` (its task), ``algo``.
    """

    def __init__(self, arrays: dict[str, np.ndarray], metadata: dict[str, Any]):
        self.arrays = {key: np.asarray(value) for key, value in arrays.items()}
        self.metadata = metadata
        self._check()
        self.layers = [(op, self._weights(op)) for op in metadata["layers"]]
        self.observation_size = int(self.arrays["obs_offset"].shape[0])
        self.action_size = int(self.arrays["action_low"].shape[0])
        # A recurrent policy's state: each LSTM layer's hidden and cell values, in layer order.
        self.state_slices, start = [], 0
        for op, weights in self.layers:
            if op["op"] == "lstm":
                hidden = weights[1].shape[1]
                self.state_slices.append((slice(start, start + hidden), slice(start + hidden, start + 2 * hidden)))
                start += 2 * hidden
            else:
                self.state_slices.append(None)
        self.filter = {key: self.arrays[f"filter.{key}"].astype(np.float64) for key in FILTER_ARRAYS} \
            if "observation_filter" in metadata else None
        """A filtered policy's Kalman filter (its arrays by name), or None."""
        self.residual = None
        """A residual policy's (lqr gain, scale), or None (:data:`RESIDUAL_ARRAY`)."""
        if self.filter is not None and f"filter.{RESIDUAL_ARRAY}" in self.arrays:
            self.residual = (self.arrays[f"filter.{RESIDUAL_ARRAY}"].astype(np.float64),
                             float(metadata["observation_filter"]["residual_scale"]))
        if self.filter is not None:
            size, delay = len(self.filter["a"]), int(metadata["observation_filter"]["action_delay"])
            self.filter_slices = (slice(start, start + size), slice(start + size, start + size + delay),
                                  start + size + delay)  # the estimate, the actions in flight, the episode begun
            start += size + delay + 1
        self.state_size = start
        """Floats of state per env: 0 for a memoryless policy, 2 × hidden per LSTM layer for a recurrent one, and
        a filtered one's estimate, actions in flight and begun flag."""

    # Building -----------------------------------------------------------------------------------------
    @classmethod
    def from_layers(cls, layers, offset, scale, low, high, clip: float | None = None,
                    postprocess: str = "clip", observation_filter: dict | None = None, **metadata) -> ExportedPolicy:
        """A policy from ``layers``: ``("linear", weight (out, in), bias or None)``, ``("tanh",)``,
        ``("leaky_relu", slope)``, ``("hardtanh", min, max)``, ``("relu",)``, ``("softsign",)``, and
        ``("lstm", weight_ih (4h, in), weight_hh (4h, h), bias (4h,))`` (torch's gate order: input, forget,
        cell, output; the bias is torch's two biases summed). ``observation_filter``: a Kalman filter in front
        (the :data:`FILTER_ARRAYS` by name, ``action_delay``, and what else describes it, kept as metadata)."""
        arrays = {"obs_offset": np.asarray(offset, dtype=np.float64), "obs_scale": np.asarray(scale, np.float64),
                  "action_low": np.asarray(low, dtype=np.float64), "action_high": np.asarray(high, np.float64)}
        if observation_filter is not None:
            carried = FILTER_ARRAYS + ((RESIDUAL_ARRAY,) if RESIDUAL_ARRAY in observation_filter else ())
            described = {key: value for key, value in observation_filter.items() if key not in carried}
            arrays.update({f"filter.{key}": np.asarray(observation_filter[key], np.float64) for key in carried})
            metadata["observation_filter"] = {"kind": "kalman", **described}
        ops = []
        for index, (op, *args) in enumerate(layers):
            if op == "linear":
                weight, bias = args
                arrays[f"layer{index}.weight"] = np.asarray(weight, dtype=np.float32)
                entry = {"op": op, "weight": f"layer{index}.weight", "bias": None}
                if bias is not None:
                    arrays[f"layer{index}.bias"] = np.asarray(bias, dtype=np.float32)
                    entry["bias"] = f"layer{index}.bias"
            elif op == "lstm":
                entry = {"op": op}
                for key, value in zip(("weight_ih", "weight_hh", "bias"), args, strict=True):
                    arrays[f"layer{index}.{key}"] = np.asarray(value, dtype=np.float32)
                    entry[key] = f"layer{index}.{key}"
            elif op == "leaky_relu":
                entry = {"op": op, "slope": float(args[0])}
            elif op == "hardtanh":
                entry = {"op": op, "min": float(args[0]), "max": float(args[1])}
            else:
                entry = {"op": op}
            ops.append(entry)
        return cls(arrays, {"format": FORMAT, "version": VERSION, "layers": ops, "obs_clip": clip,
                            "postprocess": postprocess, **metadata})

    # Checks: everything a crafted file could get wrong, before anything runs ------------------------------
    def _check(self) -> None:
        meta, arrays = self.metadata, self.arrays
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            found = meta.get("format") if isinstance(meta, dict) else meta
            raise ExportError(f"not a {FORMAT} file (metadata format {found!r})")
        if meta.get("version") != VERSION:
            raise ExportError(f"{FORMAT} version {meta.get('version')!r} is not supported (this is version {VERSION})")
        for key, array in arrays.items():
            if array.dtype.kind != "f" or not np.all(np.isfinite(array)):
                raise ExportError(f"array {key!r} must hold finite floats, got dtype {array.dtype}")
        for key in ("obs_offset", "obs_scale", "action_low", "action_high"):
            if key not in arrays or arrays[key].ndim != 1 or arrays[key].size == 0:
                raise ExportError(f"array {key!r} must be a non-empty vector")
        if arrays["obs_scale"].shape != arrays["obs_offset"].shape or np.any(arrays["obs_scale"] <= 0):
            raise ExportError("obs_scale must be positive, one per observation component")
        if arrays["action_high"].shape != arrays["action_low"].shape or np.any(
                arrays["action_high"] <= arrays["action_low"]):
            raise ExportError("action_high must exceed action_low, one per action component")
        clip = meta.get("obs_clip")
        if clip is not None and not (isinstance(clip, (int, float)) and math.isfinite(clip) and clip > 0):
            raise ExportError(f"obs_clip must be a positive number or null, got {clip!r}")
        if meta.get("postprocess") not in POSTPROCESS:
            raise ExportError(f"postprocess must be one of {', '.join(POSTPROCESS)}, got {meta.get('postprocess')!r}")
        layers = meta.get("layers")
        if not isinstance(layers, list) or not layers:
            raise ExportError("layers must be a non-empty list")
        width = arrays["obs_offset"].shape[0]
        for index, op in enumerate(layers):
            if not isinstance(op, dict) or op.get("op") not in OPS:
                raise ExportError(f"layer {index}: op must be one of {', '.join(OPS)}, got {op!r}")
            if op["op"] == "linear":
                weight = arrays.get(op.get("weight"))
                if weight is None or weight.ndim != 2 or weight.shape[1] != width:
                    raise ExportError(f"layer {index}: a weight of shape (out, {width}) is needed")
                width = weight.shape[0]
                if op.get("bias") is not None:
                    bias = arrays.get(op["bias"])
                    if bias is None or bias.shape != (width,):
                        raise ExportError(f"layer {index}: a bias of shape ({width},) is needed")
            if op["op"] == "lstm":
                weight_ih, weight_hh, bias = (arrays.get(op.get(key)) for key in ("weight_ih", "weight_hh", "bias"))
                if weight_ih is None or weight_ih.ndim != 2 or weight_ih.shape[1] != width or \
                        weight_ih.shape[0] % 4 or weight_ih.shape[0] == 0:
                    raise ExportError(f"layer {index}: an lstm needs a weight_ih of shape (4 × hidden, {width})")
                hidden = weight_ih.shape[0] // 4
                if weight_hh is None or weight_hh.shape != (4 * hidden, hidden):
                    raise ExportError(f"layer {index}: an lstm needs a weight_hh of shape ({4 * hidden}, {hidden})")
                if bias is None or bias.shape != (4 * hidden,):
                    raise ExportError(f"layer {index}: an lstm needs a bias of shape ({4 * hidden},)")
                width = hidden
            for key in {"leaky_relu": ("slope",), "hardtanh": ("min", "max")}.get(op["op"], ()):
                if not (isinstance(op.get(key), (int, float)) and math.isfinite(op[key])):
                    raise ExportError(f"layer {index}: {op['op']} needs a finite {key!r}")
        if width != arrays["action_low"].shape[0]:
            raise ExportError(f"the network gives {width} outputs for {arrays['action_low'].shape[0]} actions")
        if "observation_filter" in meta or any(key.startswith("filter.") for key in arrays):
            self._check_filter()

    def _check_filter(self) -> None:
        meta, arrays = self.metadata, self.arrays
        described = meta.get("observation_filter")
        if not isinstance(described, dict) or described.get("kind") != "kalman":
            raise ExportError(f"observation_filter must be a mapping of kind 'kalman' beside the filter's arrays, "
                              f"got {described!r}")
        delay = described.get("action_delay")
        if isinstance(delay, bool) or not isinstance(delay, int) or not 0 <= delay <= MAX_DELAY:
            raise ExportError(f"observation_filter: action_delay must be a whole number of steps in [0, {MAX_DELAY}], "
                              f"got {delay!r}")
        missing = [key for key in FILTER_ARRAYS if f"filter.{key}" not in arrays]
        if missing:
            raise ExportError(f"observation_filter: the array filter.{missing[0]} is missing")
        size = arrays["filter.a"].shape[0] if arrays["filter.a"].ndim == 2 else 0
        shapes = {"a": (size, size), "b": (size,), "c": (4, size), "gain": (size, 4), "start_gain": (size, 4)}
        for key, shape in shapes.items():
            if size < 4 or arrays[f"filter.{key}"].shape != shape:
                raise ExportError(f"observation_filter: filter.{key} must have shape {shape} for an estimate of "
                                  f"{max(size, 4)} states (the four read ones first), got "
                                  f"{arrays[f'filter.{key}'].shape}")
        scale, gain = described.get("residual_scale"), arrays.get(f"filter.{RESIDUAL_ARRAY}")
        if (scale is None) != (gain is None):
            raise ExportError(f"observation_filter: a residual policy needs both residual_scale and the array "
                              f"filter.{RESIDUAL_ARRAY}, got {'only the scale' if gain is None else 'only the gain'}")
        if scale is not None:
            if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not 0 < scale <= 2:
                raise ExportError(f"observation_filter: residual_scale must be a number in (0, 2], got {scale!r}")
            if gain.shape != (size - 1 + delay,):
                raise ExportError(f"observation_filter: filter.{RESIDUAL_ARRAY} must have shape ({size - 1 + delay},) "
                                  f"(the estimate less the bias, then the actions in flight), got {gain.shape}")
        if arrays["obs_offset"].shape[0] < 4 or arrays["action_low"].shape[0] != 1:
            raise ExportError("observation_filter: a filter reads x, phi, x_dot, phi_dot and follows one motor's "
                              "command; this policy observes "
                              f"{arrays['obs_offset'].shape[0]} values and gives {arrays['action_low'].shape[0]}")

    def network(self) -> ExportedPolicy:
        """The policy without its filter: the network that acts on the estimate (itself if it has no filter)."""
        if self.filter is None:
            return self
        arrays = {key: value for key, value in self.arrays.items() if not key.startswith("filter.")}
        return ExportedPolicy(arrays, {key: value for key, value in self.metadata.items()
                                       if key != "observation_filter"})

    def _weights(self, op: dict):
        if op["op"] == "lstm":
            return tuple(self.arrays[op[key]] for key in ("weight_ih", "weight_hh", "bias"))
        if op["op"] != "linear":
            return None
        bias = self.arrays[op["bias"]] if op.get("bias") is not None else None
        return self.arrays[op["weight"]], bias

    # Running --------------------------------------------------------------------------------------------
    def preprocess(self, observation) -> np.ndarray:
        """The network's input, float32: (obs - offset) / scale, clipped; computed in float64 as SB3 does."""
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim != 2 or obs.shape[1] < self.observation_size:
            raise ValueError(f"observation must have shape (n, >= {self.observation_size}) or "
                             f"(>= {self.observation_size},), got {obs.shape}")
        x = (obs[:, :self.observation_size] - self.arrays["obs_offset"]) / self.arrays["obs_scale"]
        clip = self.metadata.get("obs_clip")
        if clip is not None:
            x = np.clip(x, -clip, clip)
        return x.astype(np.float32)

    def __call__(self, observation) -> np.ndarray:
        """Actions (n, act) as float32 for observations (n, >= obs), or one action (act,) for one observation
        (obs,), as ``env.step`` takes it; the leading columns are read. A recurrent policy (``state_size`` > 0)
        needs its state: :meth:`step`, or :func:`segway_gym.export.load_policy`'s shell that keeps it."""
        if self.state_size:
            raise ExportError("a policy with state (recurrent, or behind a filter) acts on it too: call "
                              "step(observation, state), or load "
                              "it with segway_gym.export.load_policy, which keeps the state per episode")
        return self.step(observation)[0]

    def initial_state(self, num_envs: int) -> np.ndarray:
        """The state of ``num_envs`` episodes at their start: zeros (n, state_size), as RecurrentPPO starts."""
        return np.zeros((num_envs, self.state_size), dtype=np.float32)

    def step(self, observation, state=None) -> tuple[np.ndarray, np.ndarray]:
        """``(actions, next state)`` for observations (n, >= obs) and the state (n, state_size) they act in (None:
        an episode's start); one observation (obs,) and one state (state_size,) give one action and state."""
        if np.ndim(observation) == 1:
            actions, state = self.step(np.asarray(observation)[None],
                                       None if state is None else np.asarray(state)[None])
            return actions[0], state[0]
        if self.filter is not None:
            observation = np.array(observation, dtype=np.float64)
            if state is not None and np.shape(state) == (len(observation), self.state_size):
                estimate, begun = self._filter_state(np.asarray(state, dtype=np.float64))[::2]
            else:  # a start (or a state of the wrong shape, which the check below refuses)
                estimate, begun = np.zeros((len(observation), len(self.filter["a"]))), np.zeros(len(observation))
            f = self.filter
            estimate = filtering.update(estimate, observation[:, :4], begun < 0.5, f["gain"], f["start_gain"], f["c"])
            observation[:, :4] = estimate[:, :4]
        x = self.preprocess(observation)
        if state is None:
            state = self.initial_state(len(x))
        state = np.asarray(state, dtype=np.float32)
        if state.shape != (len(x), self.state_size):
            raise ValueError(f"state must have shape ({len(x)}, {self.state_size}), got {state.shape}")
        next_state = np.empty_like(state)
        for (op, weights), slices in zip(self.layers, self.state_slices, strict=True):
            name = op["op"]
            if name == "lstm":
                weight_ih, weight_hh, bias = weights
                hidden, cell = state[:, slices[0]], state[:, slices[1]]
                gates = x @ weight_ih.T + hidden @ weight_hh.T + bias
                size = weight_hh.shape[1]
                sigmoid = np.float32(0.5) + np.float32(0.5) * np.tanh(np.float32(0.5) * gates)  # no exp overflow
                cell = sigmoid[:, size:2 * size] * cell + sigmoid[:, :size] * np.tanh(gates[:, 2 * size:3 * size])
                x = sigmoid[:, 3 * size:] * np.tanh(cell)
                next_state[:, slices[0]], next_state[:, slices[1]] = x, cell
            elif name == "linear":
                weight, bias = weights
                x = x @ weight.T
                if bias is not None:
                    x = x + bias
            elif name == "tanh":
                x = np.tanh(x)
            elif name == "relu":
                x = np.maximum(x, np.float32(0))
            elif name == "leaky_relu":
                x = np.where(x >= 0, x, x * np.float32(op["slope"]))
            elif name == "hardtanh":
                x = np.clip(x, np.float32(op["min"]), np.float32(op["max"]))
            elif name == "softsign":
                x = x / (np.float32(1) + np.abs(x))
        low, high = self.arrays["action_low"], self.arrays["action_high"]
        post = self.metadata["postprocess"]
        if post == "clip":
            actions = np.clip(x, low, high).astype(np.float32)
        else:
            if post == "tanh_rescale":
                x = np.tanh(x)
            actions = (low + 0.5 * (x.astype(np.float64) + 1.0) * (high - low)).astype(np.float32)
        if self.filter is not None:  # the estimate follows the command the motor gets this step
            in_flight = self._filter_state(state.astype(np.float64))[1]
            if self.residual is not None:  # lqg's action on the estimate, and the network's scaled on top
                gain, scale = self.residual
                feedback = np.concatenate([estimate[:, :-1], in_flight], axis=1)
                residual = np.clip(actions[:, :1].astype(np.float64), -1.0, 1.0)
                actions = np.clip(-(feedback @ gain)[:, None] + scale * residual, -1.0, 1.0).astype(np.float32)
            commanded = np.clip(actions[:, 0].astype(np.float64), -1.0, 1.0)
            in_flight, command = filtering.shift(in_flight, commanded)
            estimate = filtering.predict(estimate, command, self.filter["a"], self.filter["b"])
            estimate_slice, flight_slice, begun_column = self.filter_slices
            next_state[:, estimate_slice], next_state[:, flight_slice] = estimate, in_flight
            next_state[:, begun_column] = 1.0
        return actions, next_state

    def _filter_state(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(estimate, actions in flight, begun flag) of a filtered policy's (n, state_size) state."""
        estimate_slice, flight_slice, begun_column = self.filter_slices
        return state[:, estimate_slice], state[:, flight_slice], state[:, begun_column]

    # Files ----------------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the ``.npz`` (the arrays and the JSON ``metadata``); no pickle inside."""
        path = Path(path)
        if path.suffix != ".npz":
            raise ExportError(f"{path}: an exported policy's arrays go in a .npz file")
        with open(path, "wb") as handle:
            np.savez(handle, metadata=np.array(json.dumps(self.metadata, sort_keys=True)), **self.arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> ExportedPolicy:
        """Read a ``.npz`` written by :meth:`save`: no pickle is ever loaded, every array's header is checked
        against what the file holds before anything is allocated, and every shape and value after."""
        path = Path(path)
        try:
            check_arrays(path)
            with np.load(path, allow_pickle=False) as data:
                arrays = {key: data[key] for key in data.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:  # ValueError: objects (pickles)
            raise ExportError(f"{path}: not a readable exported policy ({error})") from None
        text = arrays.pop("metadata", None)
        if text is None or text.dtype.kind != "U" or text.ndim != 0:
            raise ExportError(f"{path}: no JSON metadata entry")
        try:
            metadata = json.loads(str(text))
        except RecursionError:
            raise ExportError(f"{path}: its metadata is nested too deep to be a policy's") from None
        except ValueError as error:
            raise ExportError(f"{path}: its metadata is not JSON ({error})") from None
        try:
            return cls(arrays, metadata)
        except ExportError as error:
            raise ExportError(f"{path}: {error}") from None
