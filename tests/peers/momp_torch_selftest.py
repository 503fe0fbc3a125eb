#!/usr/bin/env python3
"""Self-test of momp_torch.py without the C++ side: python3 tests/peers/momp_torch_selftest.py (about 1 min).

1. Math: the MDN NLL against a direct numpy loop, torch.autograd.gradcheck of the MDN loss
   (NLL + counter MSE) through the head's own Linears in float64, the MLP mixture network
   against numpy, the MDN argmax tie rule, the mixture's balance and variance reaching the
   gating network only, and the blend's epsilon.
2. Config: the presets, the old keys refused, the names and shapes `names` prints.
3. Plumbing: for PT, MOMP, PT + MDN and MOMP with MLP experts (small sizes), random float32
   parameters written with the `names` shapes, a synthetic dump made by the peer itself (float64
   values stored as float32, as the C++ would store them), then `check` must print PARITY OK;
   and a perturbed gradient, an old dump name and a wrong loss weight must fail it.
"""
import importlib.util
import json
import math
import os
import shutil
import struct
import subprocess
import sys
import tempfile

import numpy as np
import torch
import yaml

PEER = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "momp_torch.py")
spec = importlib.util.spec_from_file_location("momp_torch", PEER)
mt = importlib.util.module_from_spec(spec)
spec.loader.exec_module(mt)
torch.set_num_threads(1)
failures = []


def expect(cond, what):
    print(("ok   " if cond else "FAIL ") + what)
    if not cond:
        failures.append(what)


def write_safetensors(path, tensors):
    header, blobs, off = {}, [], 0
    for name, a in tensors.items():
        a = np.ascontiguousarray(a, dtype=np.float32)
        header[name] = {"dtype": "F32", "shape": list(a.shape), "data_offsets": [off, off + a.nbytes]}
        blobs.append(a.tobytes())
        off += a.nbytes
    h = json.dumps(header).encode()
    h += b" " * ((8 - len(h) % 8) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(h)) + h + b"".join(blobs))


# ---------------------------------------------------------------------------------------------
# 1. Math

def mdn_nll_numpy(logits, mean, var, y, lengths):
    B, T, N = logits.shape
    total, count = 0.0, 0
    for b in range(B):
        for t in range(lengths[b]):
            l = logits[b, t] - logits[b, t].max()
            pi = np.exp(l) / np.exp(l).sum()
            p = 0.0
            for n in range(N):
                dens = 1.0
                for j in range(y.shape[-1]):
                    v = var[b, t, n, j]
                    dens *= math.exp(-0.5 * (y[b, t, j] - mean[b, t, n, j]) ** 2 / v) / math.sqrt(2 * math.pi * v)
                p += pi[n] * dens
            total += -math.log(p)
            count += 1
    return total / count


rng = np.random.default_rng(0)
B, T, N, J = 3, 5, 4, 6
lengths = np.array([5, 2, 3])
logits, mean = rng.normal(size=(B, T, N)), rng.normal(size=(B, T, N, J)) * 0.5
var, y = np.exp(rng.normal(size=(B, T, N, J)) * 0.3) + 1e-4, rng.normal(size=(B, T, J)) * 0.5
valid = mt.length_mask(torch.tensor(lengths), T)
ours = float(mt.mdn_nll(*(torch.tensor(a) for a in (logits, mean, var, y)), valid))
ref = mdn_nll_numpy(logits, mean, var, y, lengths)
expect(abs(ours - ref) <= 1e-12 * abs(ref), f"mdn_nll {ours:.12f} = numpy loop {ref:.12f}")
# Far from every component: the log-sum-exp stays finite where the plain product underflows.
far = float(mt.mdn_nll(torch.tensor(logits), torch.tensor(mean), torch.tensor(var) * 1e-6, torch.tensor(y) + 50, valid))
expect(math.isfinite(far) and far > 1e6, f"mdn_nll far from the means is finite ({far:.3e})")

# gradcheck: the MDN head's loss terms as a function of r and of every head parameter.
head = mt.MdnHead({"num_components": 3, "var_floor": 1e-4}, 8).double()
for p in head.parameters():
    torch.nn.init.normal_(p, std=0.2)
target = torch.tensor(rng.normal(size=(2, 4, mt.FRAME_SIZE)) * 0.3)
target[1, 3] = 0  # a padded frame
target[0, 1, -1] = 0  # a zero counter: masked out of the regression term
lens = torch.tensor([4, 3])
r = torch.tensor(rng.normal(size=(2, 4, 8)), requires_grad=True)
params = list(head.parameters())
names = [n for n, _ in head.named_parameters()]
functional_call = getattr(getattr(torch, "func", None), "functional_call", None)
if functional_call is None:  # torch < 2.0
    from torch.nn.utils.stateless import functional_call


def head_loss(r_, *ps):
    out = functional_call(head, dict(zip(names, ps)), (r_, lens))
    terms = head.losses(out, target, lens)
    return terms["mdn_nll"] + 3.0 * terms["regression"]


inputs = (r,) + tuple(p.detach().clone().requires_grad_(True) for p in params)
expect(torch.autograd.gradcheck(head_loss, inputs, eps=1e-6, atol=1e-7, rtol=1e-5),
       "gradcheck: MDN mdn_nll + regression w.r.t. r and logits/mean/log_var/counter weights and biases")
# The frames: the mean of the first largest logit (ties: lowest index) and the counter.
with torch.no_grad():
    head.logits.weight.zero_()
    head.logits.bias.copy_(torch.tensor([0.5, 2.0, 2.0]))
    o = head(r, lens)
    expect(torch.equal(o["frames"][..., :mt.JOINTS], o["mdn_mean"][:, :, 1]) and
           torch.equal(o["frames"][..., mt.JOINTS:], o["counter"]), "MDN frames: tie between 1 and 2 takes 1; counter last")
    head.tie = 1e-5
    o = head(r, lens)
    expect("frames_alt" in o and torch.equal(o["frames_alt"][..., :mt.JOINTS], o["mdn_mean"][:, :, 2]),
           "MDN tie: frames_alt is the runner-up")
    g = o["frames_alt"]
    o = head(r, lens, guide=g)
    expect(torch.equal(o["frames"], g), "MDN tie: the guide picks the C++ choice")
    head.tie = 0.0

# The MLP mixture network against numpy.
net = mt.MlpNet(6, 5, {"hidden_size": 7, "dropout": 0.0}).double()
for p in net.parameters():
    torch.nn.init.normal_(p)
x = rng.normal(size=(2, 3, 6))
W1, b1, W2, b2 = (p.detach().numpy() for p in (net.linear_in.weight, net.linear_in.bias, net.linear_out.weight, net.linear_out.bias))
expect(np.allclose(net(torch.tensor(x), None).detach().numpy(), np.maximum(x @ W1.T + b1, 0) @ W2.T + b2, rtol=1e-13),
       "MlpNet = linear_out(relu(linear_in(r)))")

# The mixture head: L_B + L_V reach the gating network only (a pass on r.detach()), and the
# blend's epsilon mixes (1 - eps) alpha + eps / K_active over the unmasked experts.
SMALL_NET = {"hidden_size": 8, "num_layers": 1, "num_heads": 2, "ff_size": 16}
mix_opts = mt.MotionPrimitivesHead.options({"num_experts": 3, "expert": SMALL_NET, "gating": SMALL_NET}, "mix")
mix = mt.MotionPrimitivesHead(mix_opts, 8).double()
upstream = torch.nn.Linear(5, 8).double()  # stands in for the translation network
x = torch.tensor(rng.normal(size=(2, 4, 5)))
mlens = torch.tensor([4, 3])
mix.zero_grad(), upstream.zero_grad()
out = mix(upstream(x), mlens)
lb, lv = mix.gate_losses(out["alpha_regularised"], mlens)
(lb + lv).backward()
gating_grad = torch.cat([p.grad.flatten() for p in mix.gating.parameters()])
expect(all(p.grad is None or not p.grad.any() for p in upstream.parameters()) and
       all(p.grad is None for p in mix.experts.parameters()) and gating_grad.abs().sum() > 0,
       "mixture: L_B + L_V give the upstream (translation) and the experts no gradient, the gating network some")
mix.zero_grad()
with torch.no_grad():
    r_const = upstream(x)
sum(mix.gate_losses(mix(r_const, mlens)["alpha"], mlens)).backward()  # a G step: r constant, one pass
expect("alpha_regularised" not in mix(r_const, mlens) and
       torch.equal(torch.cat([p.grad.flatten() for p in mix.gating.parameters()]), gating_grad),
       "mixture: the pass on r.detach() gives the gating network a G step's gradient of L_B + L_V")
upstream.zero_grad()
reg = mix(upstream(x), mlens)["frames"].square().sum()
reg.backward()
expect(upstream.weight.grad.abs().sum() > 0, "mixture: the regression still reaches the upstream network")
mix_opts_eps = dict(mix_opts, epsilon=0.4, masked_experts=[1])
mix_eps = mt.MotionPrimitivesHead(mix_opts_eps, 8).double()
mix_eps.load_state_dict(mix.state_dict())
with torch.no_grad():
    o = mix_eps(r_const, mlens)
    a, ye = o["alpha"].numpy(), o["experts"].numpy()
    w = np.where(np.arange(3) == 1, 0.0, 0.6 * a + 0.4 / 2)
    expect(np.all(a[..., 1] == 0) and np.allclose(o["frames"].numpy(), (w[..., None] * ye).sum(axis=2), rtol=1e-13),
           "mixture: blend weights (1 - eps) alpha + eps / K_active, 0 on a masked expert")

# ---------------------------------------------------------------------------------------------
# 2. Config

SMALL_STACK = {"num_layers": 1, "num_heads": 2, "hidden_size": 16, "ff_size": 32, "dropout": 0.0,
               "pt_fixed_ff_dropout": False, "embeddings": {"embedding_dim": 16, "dropout": 0.0}}
SMALL_CT = {"hidden_size": 8, "num_layers": 1, "num_heads": 2, "ff_size": 16}
MODELS = {
    "pt": {"type": "progressive_transformer"},
    "momp": {"type": "momp", "pose_head": {"type": "motion_primitives", "num_experts": 3,
                                           "expert": SMALL_CT, "gating": SMALL_CT}},
    "pt_mdn": {"type": "progressive_transformer", "pose_head": {"type": "mdn", "num_components": 3}},
    "momp_mlp": {"type": "momp", "pose_head": {"type": "motion_primitives", "num_experts": 3,
                                               "expert": {"type": "mlp", "hidden_size": 12}, "gating": SMALL_CT}},
}


def model_cfg(name):
    m = {"gaussian_noise": False, "noise_rate": 5, "encoder": dict(SMALL_STACK, type="transformer_encoder"),
         "decoder": dict(SMALL_STACK, type="transformer_decoder")}
    m.update(json.loads(json.dumps(MODELS[name])))
    return {"model": m}


def raises(cfg, what, needle):
    try:
        mt.build_model(cfg, 10, 7)
    except (ValueError, KeyError) as e:
        expect(needle in str(e), f"refused: {what} ({e})")
        return
    expect(False, f"refused: {what}")


c = model_cfg("pt"); c["model"]["ctc_head"] = True
raises(c, "old model.ctc_head", "ctc_head is gone")
c = model_cfg("pt"); c["model"]["mixture"] = {}
raises(c, "old model.mixture", "mixture is gone")
c = model_cfg("momp"); c["model"]["pose_head"]["input_size"] = 16
raises(c, "old pose_head.input_size", "input_size is gone")
c = model_cfg("momp"); c["model"]["pose_head"]["lambda_balance"] = 1
raises(c, "old pose_head.lambda_balance", "lambda_balance is gone")
c = model_cfg("pt"); c["model"]["type"] = "pose_model"
raises(c, "pose_model without pose_head", "required")
c = model_cfg("pt_mdn"); c["model"]["pose_head"]["num_experts"] = 3
raises(c, "an mdn key it does not have", "unknown key")
c = model_cfg("momp_mlp"); c["model"]["pose_head"]["expert"]["num_layers"] = 2
raises(c, "an mlp key it does not have", "unknown key")
c = model_cfg("momp"); c["model"]["aux_head"] = None
raises(c, "aux_head: (null)", "empty")

shapes = lambda cfg, g=7: mt.checkpoint_shapes(mt.build_model(cfg, 10, g))
s = shapes(model_cfg("pt"))
expect(s.get("model.pose_head.weight") == (151, 16) and not any("aux_head" in n for n in s),
       "PT: model.pose_head.weight [151, 16], no aux head")
s = shapes(model_cfg("momp"))
expect(s["model.aux_head.weight"] == (7, 16) and s["model.aux_head.bias"] == (7,) and
       s["model.pose_head.experts.input_layer.weight"] == (3, 8, 16) and
       s["model.pose_head.experts.output_layer.weight"] == (3, 151, 8) and
       s["model.pose_head.gating.output_layer.weight"] == (1, 3, 8) and
       s["model.pose_head.gating.layers.0.feed_forward.linear_in.bias"] == (1, 16), "MOMP: aux_head, stacked experts, gating [1, ...]")
c = model_cfg("momp"); c["model"]["aux_head"] = "none"
expect(not any("aux_head" in n for n in shapes(c)), "momp with aux_head: none has no CTC head")
c = {"model": dict(model_cfg("pt")["model"], type="momp")}
s = shapes(c)
expect(s["model.pose_head.experts.input_layer.weight"] == (8, 128, 16) and "model.aux_head.weight" in s,
       "momp preset: 8 causal_transformer experts (hidden 128) and the ctc head")
c = {"model": dict(model_cfg("pt_mdn")["model"], type="pose_model")}
expect(set(shapes(c)) == set(shapes(model_cfg("pt_mdn"))), "pose_model with pose_head mdn = PT + MDN")
s = shapes(model_cfg("pt_mdn"))
expect({k: v for k, v in s.items() if k.startswith("model.pose_head.")} ==
       {"model.pose_head.logits.weight": (3, 16), "model.pose_head.logits.bias": (3,),
        "model.pose_head.mean.weight": (450, 16), "model.pose_head.mean.bias": (450,),
        "model.pose_head.log_var.weight": (450, 16), "model.pose_head.log_var.bias": (450,),
        "model.pose_head.counter.weight": (1, 16), "model.pose_head.counter.bias": (1,)}, "PT + MDN: the MDN tensors")
s = shapes(model_cfg("momp_mlp"))
expect({k: v for k, v in s.items() if k.startswith("model.pose_head.experts.")} ==
       {"model.pose_head.experts.linear_in.weight": (3, 12, 16), "model.pose_head.experts.linear_in.bias": (3, 12),
        "model.pose_head.experts.linear_out.weight": (3, 151, 12), "model.pose_head.experts.linear_out.bias": (3, 151)},
       "MOMP MLP experts: linear_in/linear_out stacked [K, ...]")
c = model_cfg("momp_mlp"); c["model"]["pose_head"]["gating"] = {"type": "mlp"}
s = shapes(c)
expect(s["model.pose_head.gating.linear_in.weight"] == (1, 256, 16) and s["model.pose_head.gating.linear_out.bias"] == (1, 3),
       "MLP gating: default hidden 256, [1, ...], out K")

# ---------------------------------------------------------------------------------------------
# 3. Plumbing: a synthetic dump per model, then `check`.

WEIGHTS = {"regression": 1.0, "balance": 0.5, "variance": 0.25, "ctc": 2.0, "mdn_nll": 1.5}


def make_dump(name, root):
    d = os.path.join(root, name)
    os.makedirs(d, exist_ok=True)
    cfg = model_cfg(name)
    Bq, Nf, S, L, V, G = 4, 9, 5, 3, 10, 7
    r = np.random.default_rng(list(MODELS).index(name) + 1)
    flen = np.array([9, 7, 4, 8])
    frames = np.zeros((Bq, Nf, 151), np.float32)
    data_dir = os.path.join(d, "data")
    os.makedirs(data_dir, exist_ok=True)
    lines = []
    for b in range(Bq):
        raw = r.normal(size=(flen[b], 151)).astype(np.float32) * 0.5
        raw[:, -1] = np.linspace(0, 1, flen[b])  # the counter (frame 0 is 0: masked in PT's MSE)
        frames[b, : flen[b]] = raw + 1e-8
        lines.append(" ".join(f"{v:.9g}" for v in raw.reshape(-1)))
    for i, split in enumerate(("train", "dev", "test")):  # 2 + 1 + 1 sequences
        chunk = lines[:2] if i == 0 else [lines[1 + i]]
        with open(os.path.join(data_dir, f"{split}.skels"), "w") as f:
            f.write("\n".join(chunk) + "\n")
    cfg["data"] = {s_: os.path.join(data_dir, s_) for s_ in ("train", "dev", "test")}
    with open(os.path.join(d, "config.yaml"), "w") as f:
        yaml.safe_dump(cfg, f)
    model = mt.build_model(cfg, V, G).double()
    params = {}
    for n, shape in mt.checkpoint_shapes(model).items():
        scale = 0.1 if n.endswith("bias") else 1.0 / math.sqrt(shape[-1])
        params[n] = (r.normal(size=shape) * scale + (1.0 if "norm.weight" in n else 0.0)).astype(np.float32)
    params["model.src_embed.weight"][1] = 0
    write_safetensors(os.path.join(d, "model.safetensors"), params)
    mt.load_checkpoint(model, os.path.join(d, "model.safetensors"))
    model.train()
    src = torch.tensor(r.integers(2, V, size=(Bq, S)))
    src_lengths = torch.tensor([5, 3, 4, 2])
    gloss = torch.tensor(r.integers(1, G, size=(Bq, L)))
    gloss_lengths = torch.tensor([3, 2, 1, 2])
    fr = torch.tensor(frames, dtype=torch.float64)
    trg_lengths = torch.tensor(flen) - 1
    batch = {"trg_lengths": trg_lengths, "gloss": gloss, "gloss_lengths": gloss_lengths, "gloss_blank": 0}
    out = model(src, src_lengths, fr[:, :-1], trg_lengths)
    losses = model.losses(out, fr[:, 1:], batch)
    weights = {t: WEIGHTS[t] for t in model.loss_terms()}
    losses["total"] = sum(weights[t] * losses[t] for t in weights)
    model.zero_grad()
    losses["total"].backward()
    dump = {"batch.frames": frames, "batch.frame_lengths": flen, "batch.src": src.numpy(),
            "batch.src_lengths": src_lengths.numpy(), "batch.gloss": gloss.numpy(), "batch.gloss_lengths": gloss_lengths.numpy()}
    dump.update({f"loss.{k}": v.detach().numpy().reshape(1) for k, v in losses.items()})
    for k in ("frames", "r", "alpha"):
        if k in out:
            dump[f"forward.{k}"] = out[k].detach().numpy()
    layout = mt.checkpoint_layout(model)
    for n in layout:
        dump["grad." + n[len("model."):]] = mt.stacked_grad(model, n, layout).numpy()
    dec = mt.greedy_decode(model, src, src_lengths, fr[:, 0], 12)
    dump["decode.frames"], dump["decode.lengths"] = dec.numpy(), np.full(Bq, 13)
    write_safetensors(os.path.join(d, "dump.safetensors"), dump)
    meta = {"model": cfg["model"]["type"], "pose_head": model.pose_head.type_name, "loss_weights": weights,
            "src_vocab": V, "gloss_vocab": G, "gloss_blank": 0, "src_pad": 1,
            "decode": {"timing": "free", "steps": 12, "seed": "trg_input[:, 0]"}}
    with open(os.path.join(d, "meta.json"), "w") as f:
        json.dump(meta, f)
    return d, dump, meta


def run_check(d, *extra):
    p = subprocess.run([sys.executable, PEER, "check", "--config", os.path.join(d, "config.yaml"), "--dump", d] + list(extra),
                       capture_output=True, text=True)
    return p.returncode, p.stdout + p.stderr


root = tempfile.mkdtemp(prefix="momp_peer_selftest_")
for name in MODELS:
    d, dump, meta = make_dump(name, root)
    rc, log = run_check(d)
    ok = rc == 0 and "PARITY OK" in log and "FAIL" not in log and "data check skipped" not in log
    expect(ok, f"{name}: check on its synthetic dump passes ({sum(1 for l in log.splitlines() if l.startswith('ok '))} checks)")
    if not ok:
        print(log[-4000:])
    p = subprocess.run([sys.executable, PEER, "names", "--config", os.path.join(d, "config.yaml"), "--src-vocab", "10",
                        "--gloss-vocab", "7"], capture_output=True, text=True)
    printed = {l.split(" ", 1)[0] for l in p.stdout.splitlines()}
    expect(printed == {"model." + k[5:] for k in dump if k.startswith("grad.")}, f"{name}: names lists every tensor")
    rc, log = run_check(d, "--tol", "1e-12")  # every float32 rounding above it: the ReLU span path runs
    expect(rc == 1 and "ReLU inputs within" in log and "Traceback" not in log, f"{name}: the ReLU-kink span path runs")
    # Negative cases, each on a copy of the dump.
    g = sorted(k for k in dump if k.startswith("grad.pose_head."))[-1]
    bad = dict(dump); bad[g] = dump[g] * 1.01
    write_safetensors(os.path.join(d, "dump.safetensors"), bad)
    rc, log = run_check(d)
    expect(rc != 0 and f"FAIL grad     {g[5:]}" in log, f"{name}: a 1% error in {g} fails")
    bad = dict(dump); bad["forward.y"] = bad.pop("forward.frames")
    write_safetensors(os.path.join(d, "dump.safetensors"), bad)
    rc, log = run_check(d)
    expect(rc != 0 and "forward.y" in log and "forward.frames: not in the dump" in log, f"{name}: the old name forward.y fails")
    write_safetensors(os.path.join(d, "dump.safetensors"), dump)
    first = next(iter(meta["loss_weights"]))  # the pose head's first term (the largest here)
    m2 = dict(meta, loss_weights=dict(meta["loss_weights"], **{first: meta["loss_weights"][first] * 1.1}))
    with open(os.path.join(d, "meta.json"), "w") as f:
        json.dump(m2, f)
    rc, log = run_check(d)
    expect(rc != 0 and "FAIL loss     total" in log, f"{name}: a 10% wrong {first} weight fails loss.total")
    m2 = dict(meta, loss_weights={"ctc": 2, "regression": 1, "balance": 1, "variance": 1, "mdn_nll": 1})
    with open(os.path.join(d, "meta.json"), "w") as f:
        json.dump(m2, f)
    rc, log = run_check(d)
    expect(rc != 0 and "is no term of this model" in log, f"{name}: a weight for a term the model lacks is refused")
    with open(os.path.join(d, "meta.json"), "w") as f:
        json.dump(meta, f)

if failures or os.environ.get("MOMP_PEER_SELFTEST_KEEP"):
    print(f"dumps kept in {root}")
else:
    shutil.rmtree(root)
print(f"self-test: {len(failures)} failure(s)" if failures else "self-test OK")
sys.exit(1 if failures else 0)
