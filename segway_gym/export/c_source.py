"""An :class:`~segway_gym.export.policy.ExportedPolicy` as dependency-free C99, for a microcontroller.

``write_c(policy, "policy.c")`` writes ``policy.c`` and ``policy.h``::

    void segway_policy(const float *obs, float *action);

A recurrent policy (``ppo_lstm``), or one behind a Kalman filter (``observation_filter: kalman``), keeps its
state in the caller's memory instead::

    void segway_policy_reset(float *state);   /* SEGWAY_POLICY_STATE_SIZE floats: an episode's start */
    void segway_policy_step(const float *obs, float *state, float *action);

``name=`` (``export.py --c-name``) names the functions something else, and the
header's macros after it (``SEGWAY_POLICY_OBS_SIZE`` by default), so that two
policies link into one firmware, and the header's include guard (``SEGWAY_POLICY_H``), so that their headers
include together wherever their files are. Every other symbol is ``static``; a name that clashes with C's
library (``tanhf``, ``exp``) or with them (``obs_offset``, ``layer0_weight``) is refused.

The weights are ``static const float`` arrays (they stay in flash), the function
allocates nothing (two stack buffers as wide as the widest layer) and calls only
``tanhf`` from libm. ``obs`` is the raw observation, ``action`` the normalised
torque command a in [-1, 1] (u = a * max_torque), as ``env.step`` takes it: one
for the planar envs, the left and the right wheel's for the two-wheeled ones.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from segway_gym.export.policy import ExportedPolicy, ExportError

FUNCTION = "segway_policy"
"""The C function's name unless ``name=`` says otherwise."""
C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if inline int long "
    "register restrict return short signed sizeof static struct switch typedef union unsigned void volatile while "
    "_Bool _Complex _Imaginary".split())


C_LIBRARY = frozenset(
    # <math.h>, with the float and long double forms of each function
    [f"{base}{suffix}" for base in (
        "acos asin atan atan2 cos sin tan acosh asinh atanh cosh sinh tanh exp exp2 expm1 frexp ilogb ldexp log "
        "log10 log1p log2 logb modf scalbn scalbln cbrt fabs hypot pow sqrt erf erfc lgamma tgamma ceil floor "
        "nearbyint rint lrint llrint round lround llround trunc fmod remainder remquo copysign nan nextafter "
        "nexttoward fdim fmax fmin fma").split() for suffix in ("", "f", "l")]
    # <stdlib.h>, <string.h>, <stdio.h>, and what a program needs
    + ("abs labs llabs div ldiv atof atoi atol atoll strtod strtof strtol strtoul malloc calloc realloc free "
       "abort exit atexit getenv system qsort bsearch rand srand memcpy memmove memset memcmp memchr strcpy "
       "strncpy strcat strncat strcmp strncmp strlen strchr strrchr strstr strtok printf fprintf sprintf "
       "snprintf scanf fopen fclose fread fwrite puts putchar getchar main isnan isinf isfinite").split())
"""C standard library functions that a policy's function must not be named (it would not link, or not compile)."""
OWN_SYMBOLS = re.compile(r"(obs_offset|obs_scale|action_low|action_high|filter_\w+|layer\d+_\w+)")
"""The generated source's own static arrays: a function of one of their names would clash with them."""


def c_name(name: str) -> str:
    """``name`` if it is a C identifier that is not a keyword (nor reserved: no leading underscore) and that, with
    the ``_reset`` and ``_step`` a policy with state adds, clashes neither with C's library nor with the source's
    own symbols; ExportError."""
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", name) or name in C_KEYWORDS:
        raise ExportError(f"--c-name must be a C identifier (letters, digits and _, starting with a letter, not a "
                          f"keyword), got {name!r}")
    for symbol in (name, f"{name}_reset", f"{name}_step"):
        if symbol in C_LIBRARY or OWN_SYMBOLS.fullmatch(symbol):
            owner = "C's library function" if symbol in C_LIBRARY else "the generated source's array"
            raise ExportError(f"--c-name {name!r} clashes with {owner} {symbol!r}: choose another name")
    return name


def guard_of(name: str) -> str:
    """The header's include guard: from the function's name (``left_policy``: ``LEFT_POLICY_H``), so that the
    headers of two differently named exports can be included together, whatever their files are called."""
    return f"{c_name(name).upper()}_H"


def _float(value) -> str:
    """A C float literal that reads back as the same float32 (9 significant digits)."""
    text = f"{float(np.float32(value)):.9g}"
    return f"{text}f" if re.search(r"[.eE]", text) else f"{text}.0f"


def _floats(values) -> str:
    """A C initialiser of float literals."""
    items = [_float(v) for v in np.asarray(values, dtype=np.float32).reshape(-1)]
    lines = [", ".join(items[i:i + 8]) for i in range(0, len(items), 8)]
    return "{\n    " + ",\n    ".join(lines) + "\n}"


def _filter_update(policy: ExportedPolicy) -> tuple[list[str], list[str]]:
    """A filtered policy's arrays, and the C of its first half (:func:`segway_gym.sim.filtering.update`): ``read``,
    the observation with its four readings replaced by the estimate ``z``."""
    f, (estimate_slice, _, begun_column) = policy.filter, policy.filter_slices
    size, start = len(f["a"]), estimate_slice.start
    definitions = [f"static const float filter_{key}[{f[key].size}] = {_floats(f[key])};" for key in
                   ("a", "b", "c", "gain", "start_gain")]
    body = [f"    /* the Kalman filter: state[{start}..] its estimate z of {size} states, state[{begun_column}] 1 once "
            "the episode has begun; the readings (obs[0..3]) give z+ and are replaced by its first four */",
            f"    double z[{size}]; /* in double, as numpy's filter: lqg's gains magnify a float's rounding */",
            f"    float read[{policy.observation_size}];",
            f"    for (i = 0; i < {policy.observation_size}; ++i) read[i] = obs[i];",
            f"    if (state[{begun_column}] < 0.5f) {{",
            f"        for (i = 0; i < {size}; ++i) {{",
            "            double s = 0.0;",
            "            for (j = 0; j < 4; ++j) s += (double)filter_start_gain[i * 4 + j] * obs[j];",
            "            z[i] = s;",
            "        }",
            "    } else {",
            "        double innovation[4];",
            "        for (j = 0; j < 4; ++j) {",
            "            double s = obs[j];",
            f"            for (k = 0; k < {size}; ++k) s -= (double)filter_c[j * {size} + k] * state[{start} + k];",
            "            innovation[j] = s;",
            "        }",
            f"        for (i = 0; i < {size}; ++i) {{",
            f"            double s = state[{start} + i];",
            "            for (j = 0; j < 4; ++j) s += (double)filter_gain[i * 4 + j] * innovation[j];",
            "            z[i] = s;",
            "        }",
            "    }",
            "    for (i = 0; i < 4; ++i) read[i] = (float)z[i];",
            ""]
    return definitions, body


def _residual(policy: ExportedPolicy) -> tuple[list[str], list[str]]:
    """A residual policy's gain, and the C of its action: lqg's on the estimate (less the bias) and the actions in
    flight, plus the scaled network action, clipped to [-1, 1]."""
    gain, scale = policy.residual
    (_, flight_slice, _), size = policy.filter_slices, len(policy.filter["a"])
    definitions = [f"static const float filter_lqr_gain[{gain.size}] = {_floats(gain)};"]
    body = ["    /* a residual on lqg: lqg's action on z (less the bias) and the actions in flight, plus "
            f"{_float(scale)} times the network's */",
            "    {",
            "        double v = action[0] < -1.0f ? -1.0f : (action[0] > 1.0f ? 1.0f : action[0]);",
            f"        double s = {scale!r} * v;",
            f"        for (i = 0; i < {size - 1}; ++i) s -= (double)filter_lqr_gain[i] * z[i];"]
    if flight_slice.stop > flight_slice.start:
        body.append(f"        for (i = 0; i < {flight_slice.stop - flight_slice.start}; ++i) "
                    f"s -= (double)filter_lqr_gain[{size - 1} + i] * state[{flight_slice.start} + i];")
    body += ["        action[0] = (float)(s < -1.0 ? -1.0 : (s > 1.0 ? 1.0 : s));", "    }"]
    return definitions, body


def _filter_predict(policy: ExportedPolicy) -> list[str]:
    """The C of a filtered policy's second half (:func:`~segway_gym.sim.filtering.shift`,
    :func:`~segway_gym.sim.filtering.predict`): the estimate carried through the command the motor gets."""
    f, (estimate_slice, flight_slice, begun_column) = policy.filter, policy.filter_slices
    size, start = len(f["a"]), estimate_slice.start
    body = [f"    /* the filter follows the command the motor gets: state[{flight_slice.start}..] the "
            f"{flight_slice.stop - flight_slice.start} actions still in flight, newest first */",
            "    {",
            "        float commanded = action[0] < -1.0f ? -1.0f : (action[0] > 1.0f ? 1.0f : action[0]);"]
    if flight_slice.stop > flight_slice.start:
        body += [f"        double command = state[{flight_slice.stop - 1}];",
                 f"        for (i = {flight_slice.stop - 1}; i > {flight_slice.start}; --i) state[i] = state[i - 1];",
                 f"        state[{flight_slice.start}] = commanded;"]
    else:
        body.append("        double command = commanded;")
    body += [f"        for (i = 0; i < {size}; ++i) {{",
             "            double s = command * filter_b[i];",
             f"            for (k = 0; k < {size}; ++k) s += (double)filter_a[i * {size} + k] * z[k];",
             f"            state[{start} + i] = (float)s;",
             "        }",
             f"        state[{begun_column}] = 1.0f;",
             "    }"]
    return body


def write_c(policy: ExportedPolicy, path: str | Path, name: str = FUNCTION) -> tuple[Path, Path]:
    """Write ``path`` (.c) and the header beside it (.h), the function called ``name``; returns both paths."""
    path = Path(path)
    function, macro = c_name(name), name.upper()
    if path.suffix != ".c":
        raise ExportError(f"{path}: the C export is a .c file (its header is written beside it)")
    header = path.with_suffix(".h")
    guard = guard_of(function)
    arrays, meta = policy.arrays, policy.metadata
    n_obs, n_act = policy.observation_size, policy.action_size
    width = max([n_obs] + [weights[0].shape[0] for op, weights in policy.layers if op["op"] == "linear"]
                + [weights[1].shape[1] for op, weights in policy.layers if op["op"] == "lstm"])
    n_state = policy.state_size
    summary = {key: meta.get(key) for key in ("algo", "env_id", "env_kwargs", "source") if key in meta}

    definitions = [
        f"static const float obs_offset[{n_obs}] = {_floats(arrays['obs_offset'])};",
        f"static const float obs_scale[{n_obs}] = {_floats(arrays['obs_scale'])};",
        f"static const float action_low[{n_act}] = {_floats(arrays['action_low'])};",
        f"static const float action_high[{n_act}] = {_floats(arrays['action_high'])};",
    ]
    body = [f"    float a[{width}], b[{width}];", "    float *x = a, *y = b, *t;",
            "    int i, j" + (", k;" if n_state else ";"), ""]
    reading = "obs"
    if policy.filter is not None:
        filter_definitions, filter_body = _filter_update(policy)
        definitions += filter_definitions
        body = body[:3] + filter_body + body[3:]
        reading = "read"
    body.append(f"    for (i = 0; i < {n_obs}; ++i) {{")
    body.append(f"        x[i] = ({reading}[i] - obs_offset[i]) / obs_scale[i];")
    if meta.get("obs_clip") is not None:
        clip = _float(meta["obs_clip"])
        body.append(f"        if (x[i] > {clip}) x[i] = {clip};")
        body.append(f"        if (x[i] < -{clip}) x[i] = -{clip};")
    body.append("    }")
    current = n_obs
    for index, ((op, weights), slices) in enumerate(zip(policy.layers, policy.state_slices, strict=True)):
        name = op["op"]
        if name == "lstm":
            weight_ih, weight_hh, bias = weights
            hidden = weight_hh.shape[1]
            definitions += [f"static const float layer{index}_weight_ih[{weight_ih.size}] = {_floats(weight_ih)};",
                            f"static const float layer{index}_weight_hh[{weight_hh.size}] = {_floats(weight_hh)};",
                            f"static const float layer{index}_bias[{bias.size}] = {_floats(bias)};"]
            h, c = slices[0].start, slices[1].start
            body += [f"    /* layer {index}: lstm {current} -> {hidden}; state[{h}..] its hidden, state[{c}..] its "
                     f"cell values; torch's gates: input, forget, cell, output */",
                     f"    for (i = 0; i < {hidden}; ++i) {{",
                     "        float g[4], cell;",
                     "        for (k = 0; k < 4; ++k) {",
                     f"            float s = layer{index}_bias[k * {hidden} + i];",
                     f"            for (j = 0; j < {current}; ++j) s += layer{index}_weight_ih[(k * {hidden} + i) * "
                     f"{current} + j] * x[j];",
                     f"            for (j = 0; j < {hidden}; ++j) s += layer{index}_weight_hh[(k * {hidden} + i) * "
                     f"{hidden} + j] * state[{h} + j];",
                     "            g[k] = s;",
                     "        }",
                     "        /* sigmoid(s) = (1 + tanh(s / 2)) / 2 */",
                     f"        cell = (0.5f + 0.5f * tanhf(0.5f * g[1])) * state[{c} + i]"
                     " + (0.5f + 0.5f * tanhf(0.5f * g[0])) * tanhf(g[2]);",
                     f"        state[{c} + i] = cell;",
                     "        y[i] = (0.5f + 0.5f * tanhf(0.5f * g[3])) * tanhf(cell);",
                     "    }",
                     f"    for (i = 0; i < {hidden}; ++i) state[{h} + i] = y[i];",
                     "    t = x; x = y; y = t;"]
            current = hidden
            continue
        if name == "linear":
            weight, bias = weights
            out = weight.shape[0]
            # Row-major (out, in), flat: one brace level, the layout of the .npz weight.
            definitions.append(f"static const float layer{index}_weight[{out * current}] = {_floats(weight)};")
            start = "0.0f"
            if bias is not None:
                definitions.append(f"static const float layer{index}_bias[{out}] = {_floats(bias)};")
                start = f"layer{index}_bias[i]"
            body += [f"    /* layer {index}: linear {current} -> {out} */",
                     f"    for (i = 0; i < {out}; ++i) {{",
                     f"        float s = {start};",
                     f"        for (j = 0; j < {current}; ++j) s += layer{index}_weight[i * {current} + j] * x[j];",
                     "        y[i] = s;",
                     "    }",
                     "    t = x; x = y; y = t;"]
            current = out
            continue
        expression = {
            "tanh": "tanhf(x[i])",
            "relu": "x[i] > 0.0f ? x[i] : 0.0f",
            "leaky_relu": f"x[i] >= 0.0f ? x[i] : x[i] * {_float(op.get('slope', 0.0))}",
            "hardtanh": (f"x[i] < {_float(op.get('min', 0.0))} ? {_float(op.get('min', 0.0))} : "
                         f"(x[i] > {_float(op.get('max', 0.0))} ? {_float(op.get('max', 0.0))} : x[i])"),
            "softsign": "x[i] / (1.0f + (x[i] < 0.0f ? -x[i] : x[i]))",
        }[name]
        body.append(f"    /* layer {index}: {name} */")
        body.append(f"    for (i = 0; i < {current}; ++i) x[i] = {expression};")
    body.append(f"    /* SB3's post-processing: {meta['postprocess']} */")
    body.append(f"    for (i = 0; i < {n_act}; ++i) {{")
    if meta["postprocess"] == "clip":
        body += ["        float v = x[i];",
                 "        if (v < action_low[i]) v = action_low[i];",
                 "        if (v > action_high[i]) v = action_high[i];",
                 "        action[i] = v;"]
    else:
        value = "tanhf(x[i])" if meta["postprocess"] == "tanh_rescale" else "x[i]"
        body.append(f"        action[i] = action_low[i] + 0.5f * ({value} + 1.0f) * (action_high[i] - action_low[i]);")
    body.append("    }")
    if policy.residual is not None:
        residual_definitions, residual_body = _residual(policy)
        definitions += residual_definitions
        body += residual_body
    if policy.filter is not None:
        body += _filter_predict(policy)

    note = json.dumps(summary, sort_keys=True).replace("*/", "* /")
    n_stack = int(meta.get("frame_stack", 1) or 1)
    stacked = (f": the last {n_stack} observations side by side, oldest first, zeros before an episode's first"
               if n_stack > 1 else "")
    if n_act == 2:  # the two-wheeled envs: the same observation head, a torque per wheel
        columns = "pitch, pitch_rate, speed, yaw_rate, ..."
        actions = "the left and the right wheel's normalised torque (tau = a * max_torque)"
    else:
        columns, actions = "x, phi, x_dot, phi_dot, ...", "the normalised torque command a (u = a * max_torque)"
    if n_state:
        recurrent = any(slices is not None for slices in policy.state_slices)
        held = " and ".join((["the LSTM's hidden and cell values"] if recurrent else [])
                            + (["the Kalman filter's estimate, the actions in flight and a flag that the episode "
                                "has begun"] if policy.filter is not None else []))
        declarations = f"""#define {macro}_STATE_SIZE {n_state}

/* A policy with state ({macro}_STATE_SIZE floats: {held}), kept in the
   caller's memory. {function}_reset sets it for an episode's start (zeros); {function}_step reads obs and
   the state, writes the action and updates the state in place.
   obs: the raw observation [{columns}] ({macro}_OBS_SIZE floats);
   action: {actions}. No allocation. */
void {function}_reset(float *state);
void {function}_step(const float *obs, float *state, float *action);"""
        functions = f"""void {function}_reset(float *state)
{{
    int i;
    for (i = 0; i < {n_state}; ++i) state[i] = 0.0f;
}}

void {function}_step(const float *obs, float *state, float *action)
{{
"""
    else:
        declarations = f"""/* obs: the raw observation [{columns}] ({macro}_OBS_SIZE floats){stacked};
   action: {actions}. No allocation, no state. */
void {function}(const float *obs, float *action);"""
        functions = f"""void {function}(const float *obs, float *action)
{{
"""
    header.write_text(f"""/* Generated by segway-gym's export.py: {note} */
#ifndef {guard}
#define {guard}

#define {macro}_OBS_SIZE {n_obs}
#define {macro}_ACTION_SIZE {n_act}
#define {macro}_FRAME_STACK {n_stack}

{declarations}

#endif
""")
    path.write_text(f"""/* Generated by segway-gym's export.py: {note} */
#include <math.h>
#include "{header.name}"

""" + "\n".join(definitions) + f"""

{functions}""" + "\n".join(body) + "\n}\n")
    return path, header
