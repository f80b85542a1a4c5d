"""A dependency-free C99 header of an exported controller.

One header, ``<math.h>`` only, no allocation, weights as ``static const float`` arrays,
functions ``static inline`` (a translation unit that includes it and uses nothing compiles
warning-free). A controller without memory gets

    void quadrl_act(const float attitude_error_rad[3], const float rates_rad_s[3],
                    float throttle[4]);

one with history (observation frames) gets a context struct with ``quadrl_init`` and
``quadrl_step``. Every operation follows :class:`~quadrl.export.reference.ReferenceController`
in the same order, in float32.

Every name the header defines starts with its prefix (``quadrl_`` for functions, types and
arrays, ``QUADRL_`` for macros by default; :func:`check_prefix`), so that headers written
with different prefixes can be included in one program side by side.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import torch

from quadrl.controllers.laws import PDGains, pd_gain_matrix
from quadrl.export.spec import Affine, Clip, ControllerSpec, History

PER_LINE = 6
DEFAULT_PREFIX = "quadrl"
_PREFIX = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


def check_prefix(prefix: object) -> None:
    """Raise ValueError unless ``prefix`` can start every C name of the header: a letter,
    then letters, digits or ``_`` (no leading ``_``: such names are reserved in C)."""
    if not isinstance(prefix, str) or not _PREFIX.fullmatch(prefix):
        raise ValueError(
            f"c_prefix={prefix!r} is invalid: expected a C identifier starting with a "
            "letter (letters, digits, _)"
        )


def _comment(text: str) -> str:
    """``text`` safe inside a ``/* */`` comment (a path may hold ``*/``)."""
    return str(text).replace("*/", "* /")


def _lit(v: float) -> str:
    if not math.isfinite(v):
        raise ValueError(f"cannot write a non-finite constant {v!r} into C")
    s = f"{v:.9g}"  # round-trips float32
    if not any(c in s for c in ".e"):
        s += ".0"
    return s + "f"


def _array(name: str, t: torch.Tensor) -> list[str]:
    vals = [_lit(float(v)) for v in t.detach().float().flatten().tolist()]
    rows = [", ".join(vals[i : i + PER_LINE]) for i in range(0, len(vals), PER_LINE)]
    return [f"static const float {name}[{len(vals)}] = {{", *(f"    {r}," for r in rows), "};"]


def _stage_code(spec: ControllerSpec, stateful: bool) -> tuple[list[str], list[str], str, int]:
    """Constants and body lines of the observation stages; the final buffer and its size."""
    consts: list[str] = []
    body = [
        "    float x0[6];",
        "    int i;",
        "    for (i = 0; i < 3; ++i) {",
        "        x0[i] = attitude_error_rad[i];",
        "        x0[3 + i] = rates_rad_s[i];",
        "    }",
    ]
    cur, dim, offset = "x0", 6, 0
    for j, st in enumerate(spec.stages):
        if isinstance(st, Affine):
            for part in ("mul", "sub", "div", "add"):
                consts += _array(f"quadrl_s{j}_{part}", getattr(st, part))
            body += [
                f"    /* stage {j}: x = (x * mul - sub) / div + add */",
                f"    for (i = 0; i < {dim}; ++i) {{",
                f"        {cur}[i] = ({cur}[i] * quadrl_s{j}_mul[i] - quadrl_s{j}_sub[i])"
                f" / quadrl_s{j}_div[i] + quadrl_s{j}_add[i];",
                "    }",
            ]
            continue
        if isinstance(st, Clip):
            body += [f"    /* stage {j}: x = clip(x, low, high) (ClipTransform) */"]
            body += [f"    for (i = 0; i < {dim}; ++i) {{"]
            if math.isfinite(st.low):
                body += [f"        {cur}[i] = fmaxf({cur}[i], {_lit(st.low)});"]
            if math.isfinite(st.high):
                body += [f"        {cur}[i] = fminf({cur}[i], {_lit(st.high)});"]
            body += ["    }"]
            continue
        assert isinstance(st, History) and stateful
        nxt, n_prev = f"x{j + 1}", st.state_dim
        body += [
            f"    /* stage {j}: the last {st.frames} inputs, oldest first (CatFrames) */",
            f"    float {nxt}[{dim * st.frames}];",
        ]
        if st.padding == "same":  # the first input after a reset fills the buffer
            body += [
                "    if (!ctx->started) {",
                f"        for (i = 0; i < {n_prev}; ++i) {{",
                f"            ctx->history[{offset} + i] = {cur}[i % {dim}];",
                "        }",
                "    }",
            ]
        body += [
            f"    for (i = 0; i < {n_prev}; ++i) {{",
            f"        {nxt}[i] = ctx->history[{offset} + i];",
            "    }",
            f"    for (i = 0; i < {dim}; ++i) {{",
            f"        {nxt}[{n_prev} + i] = {cur}[i];",
            "    }",
            f"    for (i = 0; i < {n_prev}; ++i) {{",
            f"        ctx->history[{offset} + i] = {nxt}[{dim} + i];",
            "    }",
        ]
        cur, dim, offset = nxt, dim * st.frames, offset + n_prev
    return consts, body, cur, dim


def _mlp_code(spec: ControllerSpec, x: str) -> tuple[list[str], list[str]]:
    consts: list[str] = []
    body: list[str] = ["    float out[4];"]
    col = 0
    for n, net in enumerate(spec.mlp.nets):
        src = x
        for k, (w, b) in enumerate(net):
            consts += _array(f"quadrl_n{n}_l{k}_w", w) + _array(f"quadrl_n{n}_l{k}_b", b)
            n_out, n_in = w.shape
            last = k == len(net) - 1
            dst = "out" if last else f"h{n}_{k}"
            if not last:
                body.append(f"    float {dst}[{n_out}];")
            base = col if last else 0
            body.append(
                f"    quadrl_dense_(quadrl_n{n}_l{k}_w, quadrl_n{n}_l{k}_b, {src}, "
                f"{dst} + {base}, {n_in}, {n_out}, {0 if last else 1});"
            )
            src = dst
        col += int(net[-1][0].shape[0])
    consts += _array("quadrl_center", spec.mlp.center)
    consts += _array("quadrl_half_width", spec.mlp.half_width)
    return consts, body


def _output_code(spec: ControllerSpec) -> list[str]:
    body = [
        "    for (i = 0; i < 4; ++i) {",
        "        float a = quadrl_center[i] + quadrl_half_width[i] * out[i];",
    ]
    if spec.sas is not None:
        body.append("        a = k[i] + a; /* Eq. 14: PD law plus the policy's residual */")
    body += [
        "        throttle[i] = fminf(fmaxf(a, 0.0f), 1.0f);",
        "    }",
    ]
    if spec.sas is None:
        return body
    s = spec.sas
    k = pd_gain_matrix(PDGains(k_p=s.k_p, k_d=s.k_d), torch.device("cpu"), torch.float32)
    rows = [f"        {{{', '.join(_lit(float(v)) for v in row)}}}," for row in k.tolist()]
    pre = [
        "    /* Eqs. 16-17 folded into [e, rates] @ K + T / 4 (quadrl.controllers.laws;",
        "       sign of the gains: docs/deviations.md) */",
        "    static const float K[6][4] = {",
        *rows,
        "    };",
        f"    const float lift = {_lit(s.total_lift)};",
        "    const float s6[6] = {attitude_error_rad[0], attitude_error_rad[1],",
        "                         attitude_error_rad[2], rates_rad_s[0], rates_rad_s[1],",
        "                         rates_rad_s[2]};",
        "    float k[4];",
        "    for (i = 0; i < 4; ++i) {",
        "        int j;",
        "        float acc = 0.0f;",
        "        for (j = 0; j < 6; ++j) {",
        "            acc += s6[j] * K[j][i];",
        "        }",
        "        k[i] = acc + 0.25f * lift;",
        "    }",
    ]
    return pre + body


def header_text(
    spec: ControllerSpec, guard: str = "QUADRL_POLICY_H", prefix: str = DEFAULT_PREFIX
) -> str:
    """The header as a string (see the module docstring for the interface); its names
    start with ``prefix`` (``quadrl_act``...) and its macros with ``prefix.upper()``."""
    check_prefix(prefix)
    guard = re.sub(r"[^A-Za-z0-9_]", "_", guard).upper()
    stateful = spec.stateful
    m = spec.meta
    s_consts, s_body, x, _ = _stage_code(spec, stateful)
    m_consts, m_body = _mlp_code(spec, x)
    out_body = _output_code(spec)
    lines = [
        f"/* quadrl attitude controller: {_comment(m.get('variant', '?'))}, trained on "
        f"{_comment(m.get('frames', '?'))} frames",
        f" * from {_comment(m.get('checkpoint', '?'))}.",
        " * Generated by scripts/export.py; conventions (units, signs, rotors): docs/spec.md.",
        " *",
        " * Inputs: attitude_error_rad[3] = attitude minus desired attitude",
        " *         (roll, pitch, yaw, rad), rates_rad_s[3] = angular rates (rad/s), finite.",
        " * Output: throttle[4] = Omega_i^2 / Omega_max^2 in [0, 1], rotors 1..4 (paper's order).",
        " * The actor's mean, the checkpoint's observation normalisation"
        + (", the PD stability augmentation" if spec.sas is not None else "")
        + " and the clip to [0, 1].",
        " * C99, <math.h> only, no allocation. */",
    ]
    head = len(lines)  # the comment: the only user text (paths); the code below is ours
    lines += [
        f"#ifndef {guard}",
        f"#define {guard}",
        "",
        "#include <math.h>",
        "",
        f"#define QUADRL_ANGLE_LIMIT_RAD {_lit(float(m.get('angle_limit_rad', 0.0)))}",
        f"#define QUADRL_RATE_LIMIT_RAD_S {_lit(float(m.get('rate_limit_rad_s', 0.0)))}",
    ]
    if stateful:
        lines.append(f"#define QUADRL_HISTORY_FLOATS {spec.state_dim}")
    lines += ["", *s_consts, *m_consts, ""]
    lines += [
        "/* y = W x + b (W row-major, n_out x n_in), then tanh when act */",
        "static inline void quadrl_dense_(const float *w, const float *b, const float *x, "
        "float *y, int n_in, int n_out, int act) {",
        "    int o, i;",
        "    for (o = 0; o < n_out; ++o) {",
        "        float acc = 0.0f;",
        "        for (i = 0; i < n_in; ++i) {",
        "            acc += w[o * n_in + i] * x[i];",
        "        }",
        "        acc += b[o];",
        "        y[o] = act ? tanhf(acc) : acc;",
        "    }",
        "}",
        "",
    ]
    body = [*s_body, *m_body, *out_body]
    if not stateful:
        lines += [
            "static inline void quadrl_act(const float attitude_error_rad[3], "
            "const float rates_rad_s[3], float throttle[4]) {",
            *body,
            "}",
        ]
    else:
        lines += [
            "/* Controller memory: call quadrl_init at start-up and after every reset. */",
            "typedef struct {",
            "    int started;",
            "    float history[QUADRL_HISTORY_FLOATS];",
            "} quadrl_context;",
            "",
            "static inline void quadrl_init(quadrl_context *ctx) {",
            "    int i;",
            "    ctx->started = 0;",
            "    for (i = 0; i < QUADRL_HISTORY_FLOATS; ++i) {",
            f"        ctx->history[i] = {_lit(_padding_value(spec))};",
            "    }",
            "}",
            "",
            "static inline void quadrl_step(quadrl_context *ctx, "
            "const float attitude_error_rad[3], const float rates_rad_s[3], float throttle[4]) {",
            *body,
            "    ctx->started = 1;",
            "}",
        ]
    lines += ["", f"#endif /* {guard} */", ""]
    code = "\n".join(lines[head:])
    if prefix != DEFAULT_PREFIX:  # every name of the code is written with the default one
        code = re.sub(r"\bquadrl_", f"{prefix}_", code)
        code = re.sub(r"\bQUADRL_", f"{prefix.upper()}_", code)
    return "\n".join([*lines[:head], code])


def _padding_value(spec: ControllerSpec) -> float:
    values = {st.padding_value for st in spec.stages if isinstance(st, History)}
    if len(values) > 1:
        raise ValueError(f"history stages with different padding values {sorted(values)}")
    return values.pop()


def write_c_header(spec: ControllerSpec, path: str | Path, prefix: str = DEFAULT_PREFIX) -> Path:
    """Write :func:`header_text` to ``path``, its include guard ``<PREFIX>_<NAME>_H`` from
    the prefix and the file name (a valid macro whatever the name starts with, and not a
    project's own ``POLICY_H``)."""
    path = Path(path)
    text = header_text(spec, guard=f"{prefix}_{path.stem}_H", prefix=prefix)  # checks prefix
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path
