"""The deterministic actor as dependency-free C99 (a header and a source), for flight controllers.

The network is read off rsl-rl's own export copy of the actor (`as_jit()`: observation normaliser,
MLP, deterministic head), layer by layer, so the C code computes what the TorchScript and ONNX
exports compute: the Gaussian's mean, never a sample. Weights are `static const float` arrays
printed with 10 significant digits, which round-trips every float32 exactly; the arithmetic is
float, in the order of the torch layers, and needs only <math.h>. The header documents the
observation layout and the action scaling of the checkpoint's config, as #defines a firmware
can use instead of copying numbers.
"""

from __future__ import annotations

import datetime
import math
from dataclasses import dataclass
from pathlib import Path

import torch
from rsl_rl.modules import EmpiricalNormalization
from torch import nn

from warpquad.config import TaskConfig
from warpquad.errors import ConfigError
from warpquad.observation import describe
from warpquad.tasks.cartpole import CartpoleTaskConfig
from warpquad.tasks.quad import QuadTaskConfig
from warpquad.tasks.race import RaceTaskConfig

PREFIX = "WARPQUAD_POLICY"
HEADER = "warpquad_policy.h"
SOURCE = "warpquad_policy.c"

# torch.nn.SELU's constants (Klambauer et al. 2017).
SELU_ALPHA = 1.6732632423543772848170429916717
SELU_SCALE = 1.0507009873554804934193349852946


def _f(value: float) -> str:
    """A float32 as a C literal that parses back to the same float32 ('%.9e': 10 digits > 9 needed)."""
    v = float(torch.tensor(float(value), dtype=torch.float32))
    if not math.isfinite(v):
        raise ConfigError(f"export_c: non-finite value {v} in the actor or config")
    return f"{v:.9e}f"


def _array(name: str, values: torch.Tensor, per_line: int = 6) -> str:
    flat = [_f(v) for v in values.detach().cpu().to(torch.float32).reshape(-1).tolist()]
    lines = [", ".join(flat[i : i + per_line]) for i in range(0, len(flat), per_line)]
    body = ",\n    ".join(lines)
    return f"static const float {name}[{len(flat)}] = {{\n    {body}\n}};\n"


def _activation(m: nn.Module) -> tuple[str, str] | None:
    """(description, C expression of `v`) of an element-wise activation; None if `m` is not one."""
    if isinstance(m, nn.ELU):
        return f"ELU(alpha={m.alpha})", f"v > 0.0f ? v : {_f(m.alpha)} * expm1f(v)"
    if isinstance(m, nn.CELU):
        return f"CELU(alpha={m.alpha})", f"v > 0.0f ? v : {_f(m.alpha)} * expm1f(v / {_f(m.alpha)})"
    if isinstance(m, nn.SELU):
        return "SELU", f"{_f(SELU_SCALE)} * (v > 0.0f ? v : {_f(SELU_ALPHA)} * expm1f(v))"
    if isinstance(m, nn.ReLU):
        return "ReLU", "v > 0.0f ? v : 0.0f"
    if isinstance(m, nn.LeakyReLU):
        return f"LeakyReLU({m.negative_slope})", f"v > 0.0f ? v : {_f(m.negative_slope)} * v"
    if isinstance(m, nn.Tanh):
        return "Tanh", "tanhf(v)"
    if isinstance(m, nn.Sigmoid):
        return "Sigmoid", "1.0f / (1.0f + expf(-v))"
    if isinstance(m, nn.SiLU):
        return "SiLU", "v / (1.0f + expf(-v))"
    if isinstance(m, nn.Softplus):
        beta, thr = _f(m.beta), _f(m.threshold)
        expr = f"v * {beta} > {thr} ? v : log1pf(expf(v * {beta})) / {beta}"
        return f"Softplus(beta={m.beta}, threshold={m.threshold})", expr
    if isinstance(m, nn.Mish):
        return "Mish", "v * tanhf(log1pf(expf(v)))"
    if isinstance(m, nn.GELU):
        if m.approximate == "tanh":
            c = _f(math.sqrt(2.0 / math.pi))
            return "GELU(tanh)", f"0.5f * v * (1.0f + tanhf({c} * (v + {_f(0.044715)} * v * v * v)))"
        return "GELU", f"0.5f * v * (1.0f + erff(v * {_f(math.sqrt(0.5))}))"
    return None


def actor_layers(actor: nn.Module) -> list[nn.Module]:
    """The actor's deterministic forward pass as a flat list of layers, in order.

    An rsl-rl model is first turned into its export copy (`as_jit()`), whose forward is
    normaliser -> MLP -> deterministic head. Sequentials are iterated, not walked with
    `children()`, which skips the activation instance that rsl-rl's MLP reuses for every layer.
    """
    model = actor.as_jit() if hasattr(actor, "as_jit") else actor
    if all(hasattr(model, k) for k in ("obs_normalizer", "mlp", "deterministic_output")):
        parts = [model.obs_normalizer, model.mlp, model.deterministic_output]
    else:
        parts = [model]
    layers: list[nn.Module] = []
    for part in parts:
        layers.extend(_flatten(part))
    return layers


def _flatten(m: nn.Module) -> list[nn.Module]:
    if isinstance(m, nn.Sequential):
        return [leaf for child in m for leaf in _flatten(child)]
    return [m]


@dataclass
class _Code:
    """The C of the layers: constant arrays, the body of warpquad_policy and a one-line summary each."""

    arrays: list[str]
    body: list[str]
    summary: list[str]
    n_in: int
    n_out: int
    width: int
    """Floats per scratch buffer."""
    buffers: int
    """Scratch buffers on the stack."""
    uses_linear: bool


def _in_width(layers: list[nn.Module]) -> int:
    """The observation size: that of the first layer with a size."""
    for m in layers:
        if isinstance(m, EmpiricalNormalization):
            return m.mean.numel()
        if isinstance(m, nn.Linear):
            return m.in_features
    raise ConfigError("export_c: the actor has no Linear or normaliser layer, so its input size is unknown")


def _generate(layers: list[nn.Module]) -> _Code:
    arrays: list[str] = []
    body: list[str] = []
    summary: list[str] = []
    n_in = width = max_width = _in_width(layers)
    cur = "obs"  # the buffer holding the current `width` values
    used: set[str] = set()

    def target() -> str:
        out = "buf_b" if cur == "buf_a" else "buf_a"
        used.add(out)
        return out

    n_norm = n_linear = 0  # C names count layers of a kind: layer0_weight is the first Linear's
    for m in layers:
        name = type(m).__name__
        if isinstance(m, nn.Identity) or name == "_IdentityDeterministicOutput":
            continue  # rsl-rl's Gaussian head: the action is the MLP output (the mean)
        if isinstance(m, nn.Unflatten):
            continue  # (2 n) -> (2, n) of a Beta head: the flat buffer already holds alpha then beta
        if name == "_BetaDeterministicOutput":
            # rsl-rl's Beta head: alpha, beta = softplus(raw) + 1 (torch's softplus: x above 20),
            # the action is the mean alpha / (alpha + beta) rescaled to its range.
            n = width // 2
            out = target()
            scale, offset = _f(m.range_scale), _f(m.range_offset)
            body.append(f"    /* Beta mean: alpha = softplus(x[i]) + 1, beta = softplus(x[{n} + i]) + 1 */")
            body.append(f"    for (i = 0; i < {n}; ++i) {{")
            body.append(f"        const float ra = {cur}[i], rb = {cur}[{n} + i];")
            body.append("        const float a = (ra > 20.0f ? ra : log1pf(expf(ra))) + 1.0f;")
            body.append("        const float b = (rb > 20.0f ? rb : log1pf(expf(rb))) + 1.0f;")
            body.append(f"        {out}[i] = a / (a + b) * {scale} + {offset};")
            body.append("    }")
            summary.append(f"Beta mean, alpha and beta = softplus(x) + 1, times {m.range_scale} plus {m.range_offset}")
            cur, width = out, n
            continue
        if isinstance(m, EmpiricalNormalization):
            mean, std = m.mean.reshape(-1), m.std.reshape(-1)
            if mean.numel() != width:
                raise ConfigError(f"export_c: a normaliser of {mean.numel()} values follows a layer of {width}")
            tag, n_norm = f"norm{n_norm}", n_norm + 1
            arrays += [_array(f"{tag}_mean", mean), _array(f"{tag}_std", std)]
            out = target()
            body.append(f"    /* rsl-rl EmpiricalNormalization: (x - mean) / (std + {m.eps}), no clipping */")
            body.append(f"    for (i = 0; i < {width}; ++i)")
            body.append(f"        {out}[i] = ({cur}[i] - {tag}_mean[i]) / ({tag}_std[i] + {_f(m.eps)});")
            summary.append(f"x = (x - mean) / (std + {m.eps}) (rsl-rl EmpiricalNormalization; no clipping)")
            cur = out
        elif isinstance(m, nn.Linear):
            if m.in_features != width:
                raise ConfigError(f"export_c: a Linear of {m.in_features} inputs follows a layer of {width}")
            bias = m.bias if m.bias is not None else torch.zeros(m.out_features)
            tag, n_linear = f"layer{n_linear}", n_linear + 1
            arrays += [_array(f"{tag}_weight", m.weight), _array(f"{tag}_bias", bias)]
            out = target()
            body.append(f"    /* Linear {m.in_features} -> {m.out_features} */")
            body.append(f"    linear({tag}_weight, {tag}_bias, {m.in_features}, {m.out_features}, {cur}, {out});")
            summary.append(f"Linear {m.in_features} -> {m.out_features}")
            cur, width = out, m.out_features
        elif (act := _activation(m)) is not None:
            desc, expr = act
            out = target() if cur == "obs" else cur  # in place, except on the caller's observation
            body.append(f"    /* {desc} */")
            body.append(f"    for (i = 0; i < {width}; ++i) {{")
            body.append(f"        const float v = {cur}[i];")
            body.append(f"        {out}[i] = {expr};")
            body.append("    }")
            summary.append(desc)
            cur = out
        else:
            raise ConfigError(
                f"export_c: unsupported layer {m!r} in the actor (supported: Linear, EmpiricalNormalization, "
                "Identity and the element-wise activations of rsl-rl's resolve_nn_activation)"
            )
        max_width = max(max_width, width)
    body.append(f"    for (i = 0; i < {width}; ++i)")
    body.append(f"        action[i] = {cur}[i];")
    decls = [f"    float {b}[{max_width}];" for b in sorted(used)]
    uses_linear = any(isinstance(m, nn.Linear) for m in layers)
    return _Code(arrays, [*decls, "    int i;", *body], summary, n_in, width, max_width, len(used), uses_linear)


def _comment(text: str) -> str:
    """Text safe inside a C block comment (no comment end, ASCII only)."""
    return ascii(text)[1:-1].replace("*/", "* /")


def _action_doc(cfg: TaskConfig) -> tuple[list[str], list[str]]:
    """(header comment lines, #define lines) of the action scaling of `cfg`'s task."""
    if isinstance(cfg, QuadTaskConfig):
        from warpquad.vehicle import load_vehicle

        v = load_vehicle(cfg.vehicle)
        c = cfg.controller
        lo, hi = c.f_des_g_range
        mg = v.mass * v.gravity
        doc = [
            "Action: 4 floats, the network's output as is (unclipped). warpquad's CTBR controller",
            "(warpquad/control.py: ctbr_decode) clips each to [-1, 1] and reads it as",
            "  thrust (N)    = m g (F_DES_G_LOW + (a[0] + 1) / 2 (F_DES_G_HIGH - F_DES_G_LOW))",
            "                = THRUST_MIN_N + (a[0] + 1) / 2 (THRUST_MAX_N - THRUST_MIN_N)",
            "  roll rate     = a[1] RATE_LIMIT_ROLL   (rad/s, body x)",
            "  pitch rate    = a[2] RATE_LIMIT_PITCH  (rad/s, body y, y left: nose down is positive)",
            "  yaw rate      = a[3] RATE_LIMIT_YAW    (rad/s, body z up)",
            "held for one policy step (zero-order hold), and tracked by the rate loop",
            f"u = K_p (w_des - w) + w x (J w), K_p = {c.kp} N m s/rad, on vehicle '{cfg.vehicle}'.",
            "The simulator replaces a non-finite action by 0 (mid-range thrust, zero rates).",
            f"{PREFIX}_THRUST(a0) and {PREFIX}_RATE(a, limit) below apply this scaling.",
        ]
        adaptation_defs = []
        if c.thrust_adaptation_tau > 0:  # the policy relies on it: firmware must divide the same way
            adaptation_defs = [f"#define {PREFIX}_THRUST_ADAPTATION_TAU_S {_f(c.thrust_adaptation_tau)}"]
            doc += [
                f"Trained with thrust adaptation (controller.thrust_adaptation_tau = {c.thrust_adaptation_tau:g} s):",
                "the controller divided this thrust by its per-vehicle estimate k of measured over",
                "commanded body-z specific force (the accelerometer's z over the thrust it asked of the",
                f"nominal vehicle, low-passed with time constant {PREFIX}_THRUST_ADAPTATION_TAU_S; warpquad/",
                "control.py: thrust_gain_update). Firmware should command THRUST(a0) / k in the same way,",
                "e.g. from a hover-thrust estimate; without it a heavy or weak vehicle flies low.",
            ]
        defs = [
            f"#define {PREFIX}_MASS_KG {_f(v.mass)}",
            f"#define {PREFIX}_GRAVITY_M_S2 {_f(v.gravity)}",
            f"#define {PREFIX}_F_DES_G_LOW {_f(lo)}",
            f"#define {PREFIX}_F_DES_G_HIGH {_f(hi)}",
            f"#define {PREFIX}_THRUST_MIN_N {_f(lo * mg)}",
            f"#define {PREFIX}_THRUST_MAX_N {_f(hi * mg)}",
            f"#define {PREFIX}_RATE_LIMIT_ROLL {_f(c.rate_limit_rad_s[0])}",
            f"#define {PREFIX}_RATE_LIMIT_PITCH {_f(c.rate_limit_rad_s[1])}",
            f"#define {PREFIX}_RATE_LIMIT_YAW {_f(c.rate_limit_rad_s[2])}",
            *adaptation_defs,
            "",
            f"#define {PREFIX}_CLIP(a) ((a) < -1.0f ? -1.0f : ((a) > 1.0f ? 1.0f : (a)))",
            "/* Collective thrust (N) of action[0]. */",
            f"#define {PREFIX}_THRUST(a0) \\",
            f"    ({PREFIX}_THRUST_MIN_N + \\",
            f"     0.5f * ({PREFIX}_CLIP(a0) + 1.0f) * ({PREFIX}_THRUST_MAX_N - {PREFIX}_THRUST_MIN_N))",
            f"/* Body rate (rad/s) of action[1..3], e.g. {PREFIX}_RATE(action[1], {PREFIX}_RATE_LIMIT_ROLL). */",
            f"#define {PREFIX}_RATE(a, limit) ({PREFIX}_CLIP(a) * (limit))",
        ]
        return doc, defs
    if isinstance(cfg, CartpoleTaskConfig):
        from warpquad.tasks.cartpole import CTRL_SCALE

        doc = [
            "Action: 1 float, the network's output as is (unclipped); the simulator clips it to",
            f"[-1, 1] and sets the cart motor's control to a[0] * {CTRL_SCALE} (force = gear 100 x control, N).",
        ]
        return doc, [f"#define {PREFIX}_CTRL_SCALE {_f(CTRL_SCALE)}"]
    raise ConfigError(f"export_c: no action scaling for task '{cfg.task}'")


def _task_doc(cfg: TaskConfig) -> list[str]:
    """What the policy was trained to do that is not in its inputs."""
    if isinstance(cfg, RaceTaskConfig) and cfg.race.track is None:  # race.tracks / race.generator
        n = len(cfg.race.tracks) or sum(g.num_tracks for g in cfg.race.generator)
        return [f"Task: race on {n} tracks, one drawn per episode; the gates are inputs (see the observation)."]
    if isinstance(cfg, RaceTaskConfig):
        from warpquad.tracks import load_track

        track, r = load_track(cfg.race.track), cfg.race
        if getattr(r, "gate_mode", "sphere") == "plane":
            rule = "crosses its plane forward (+x) inside the opening"
        else:
            rule = f"comes within {r.gate_radius} m of its centre"
        lines = [
            f"Task: race on track '{track.name or r.track}'; the target gate becomes the next one when",
            f"the drone {rule}" + (" (the course loops)." if track.loop else "."),
            "Gates (centre m, quaternion w,x,y,z, size w,h m; world frame):",
        ]
        if getattr(r, "gate_pos_noise", 0.0) > 0:
            lines[-1:-1] = [f"Training displaced every gate per episode by up to +-{r.gate_pos_noise} m per axis."]
        for i, g in enumerate(track.gates):
            lines.append(f"  {i}: {list(g.position)}  {list(g.quat)}  {list(g.size)}")
        return lines
    if isinstance(cfg, QuadTaskConfig):  # hover
        target = cfg.hover.target  # type: ignore[attr-defined]
        return [f"Task: hover at the fixed target {list(target)} m, world frame (not an input)."]
    return [f"Task: {cfg.task}."]


def export_c(actor: nn.Module, cfg: TaskConfig, out_dir: str | Path, checkpoint: str | Path) -> list[Path]:
    """Write `warpquad_policy.h` and `warpquad_policy.c` (the deterministic actor) into `out_dir`.

    Raises `ConfigError` for a layer the generator does not know, or when the actor's sizes do
    not fit the task config's observation layout.
    """
    code = _generate(actor_layers(actor))
    groups = cfg.actor_slots()  # the actor's slots: one layout for the kernels and this header
    slots = [name for g in groups for name in g.c_names]
    if len(slots) != code.n_in:
        raise ConfigError(f"export_c: the actor takes {code.n_in} observations, task '{cfg.task}' has {len(slots)}")
    action_doc, action_defs = _action_doc(cfg)
    n_actions = 4 if isinstance(cfg, QuadTaskConfig) else 1
    if code.n_out != n_actions:
        raise ConfigError(f"export_c: the actor outputs {code.n_out} actions, task '{cfg.task}' takes {n_actions}")
    dt = cfg.sim.physics_dt * cfg.sim.substeps
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")

    doc = [
        f"{HEADER}: the deterministic actor of a warpquad policy, in plain C99.",
        "",
        f"Generated by warpquad.export_c on {now} from",
        f"  checkpoint: {checkpoint}",
        f"  task: {cfg.task}; regenerate with: python play.py --checkpoint <checkpoint> --export",
        "",
        "warpquad_policy(obs, action) computes the mean of the policy (Gaussian or Beta; no sampling):",
        *(f"  {s}" for s in code.summary),
        f"It needs only <math.h> (link with -lm), allocates nothing, keeps {code.buffers} x {code.width} floats",
        "on the stack and is reentrant.",
        f"Call it once per policy step, every {PREFIX}_DT_S = {dt:g} s ({1.0 / dt:g} Hz:",
        "sim.physics_dt * sim.substeps), and hold the action until the next call.",
        "",
        *_task_doc(cfg),
        "",
        f"Observation: {code.n_in} floats, SI units:",
    ]
    doc += [f"  {line}" for line in describe(groups)]
    doc += ["", *action_doc]
    header = [
        "/*",
        *(f" * {_comment(line)}".rstrip() for line in doc),
        " */",
        f"#ifndef {PREFIX}_H",
        f"#define {PREFIX}_H",
        "",
        f"#define {PREFIX}_NUM_OBS {code.n_in}",
        f"#define {PREFIX}_NUM_ACTIONS {code.n_out}",
        f"#define {PREFIX}_DT_S {_f(dt)}",
        f"#define {PREFIX}_FREQ_HZ {_f(1.0 / dt)}",
        "",
        "/* Observation slots. */",
        *(f"#define {PREFIX}_OBS_{s} {i}" for i, s in enumerate(slots)),
        "",
        *action_defs,
        "",
        "#ifdef __cplusplus",
        'extern "C" {',
        "#endif",
        "",
        f"/* action[{PREFIX}_NUM_ACTIONS] = policy(obs[{PREFIX}_NUM_OBS]); see the top of this file. */",
        "void warpquad_policy(const float *obs, float *action);",
        "",
        "#ifdef __cplusplus",
        "}",
        "#endif",
        "",
        f"#endif /* {PREFIX}_H */",
    ]
    linear = [
        "/* y = W x + b, W row-major [n_out][n_in]; accumulated in float, in index order. */",
        "static void linear(const float *w, const float *b, int n_in, int n_out, const float *x, float *y)",
        "{",
        "    int i, j;",
        "    for (i = 0; i < n_out; ++i) {",
        "        float acc = b[i];",
        "        for (j = 0; j < n_in; ++j)",
        "            acc += w[i * n_in + j] * x[j];",
        "        y[i] = acc;",
        "    }",
        "}",
        "",
    ]
    source = [
        f"/* {SOURCE}: generated by warpquad.export_c on {now} from {_comment(str(checkpoint))}; see {HEADER}. */",
        f'#include "{HEADER}"',
        "",
        "#include <math.h>",
        "",
        *(a for arr in code.arrays for a in (arr.rstrip("\n"), "")),
        *(linear if code.uses_linear else []),
        "void warpquad_policy(const float *obs, float *action)",
        "{",
        *code.body,
        "}",
    ]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / HEADER, out / SOURCE]
    for path, lines in zip(paths, (header, source), strict=True):
        path.write_text("\n".join(lines) + "\n")
    return paths
