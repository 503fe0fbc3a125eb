#!/usr/bin/env python3
"""PyTorch reference implementation of momp's models, and the parity check against the C++ side.

A model is a translation network plus two swappable parts, each its own small class here
(docs/model.md; the C++ components in layers/*.cpp are mirrored key by key):

  * Translation network: source embedding + pre-norm transformer encoder, a Linear(151 -> d)
    frame embedding, pre-norm causal transformer decoder with cross-attention and a final
    LayerNorm, giving r [B, T, d]. Position t of r produces frame t+1 (Saunders et al.,
    "Progressive Transformers for End-to-End Sign Language Production", ECCV 2020, and PT's
    original model.py).
  * Pose head (`model.pose_head`): r -> frames [B, T, 151] and the head's loss terms.
      linear             LinearHead: Linear(d -> 151) without bias (PT's output layer).
      motion_primitives  MotionPrimitivesHead: K experts blended per frame by alpha =
                         softmax(gating(r)) (Saunders et al., "Mixed SIGNals: Sign Language
                         Production via a Mixture of Motion Primitives", ICCV 2021, eq. 6;
                         docs/moe.md), plus the balance and variance losses on alpha (from a
                         gating pass on r.detach(): they never reach r). The experts and the
                         gating network are mixture networks:
          causal_transformer  CausalTransformerNet: input Linear, causal pre-norm encoder
                              layers, final LayerNorm, output Linear.
          mlp                 MlpNet: Linear, ReLU, dropout, Linear, frame by frame.
      mdn                MdnHead: a mixture density network (Bishop, "Mixture Density
                         Networks", 1994) over the 150 joint values plus a regressed counter:
                         the PT + MDN baseline.
  * Aux head (`model.aux_head`, optional): ctc  CtcHead: Linear(d -> gloss vocabulary), CTC.

`model.type` is a preset of the two heads: progressive_transformer (pose head linear, no aux
head), momp (motion_primitives with every default, ctc), pose_model (pose head required, no aux
head); `pose_head` / `aux_head` in the config replace the preset's.

Sizes and options come from the same YAML config the C++ reads (the `model:` section, with the
same defaults and the same unknown-key errors as the C++ readers). Parameters load from momp's
safetensors checkpoint: tensor `model.<module path>` maps to the torch parameter of the same
path; a mixture's experts are stored stacked ([K, ...] per tensor) and its gating network with
a leading group dimension of 1, so `model.pose_head.experts.X[k]` is
`pose_head.experts.<k>.X` here and `model.pose_head.gating.X[0]` is `pose_head.gating.X`.
Every checkpoint tensor must be used and every torch parameter loaded.

Usage:
  momp_torch.py check --config DUMP/config.yaml --dump DUMP
      recomputes, in float64, every loss term of the model's heads and the total
      (sum_term meta.json loss_weights[term] * term), the gradient of every parameter after
      backward of the total and a greedy decode of the dump's batch, compares them with the
      C++ values in DUMP/dump.safetensors (relative error max|a-b| / max|b| per tensor,
      tolerance 1e-4) and exits non-zero on any failure. tests/test_parity.cpp writes the dump
      and runs this; docs/parity.md describes it.
  momp_torch.py names --config CONFIG --src-vocab V [--gloss-vocab G]
      prints the checkpoint tensor names and shapes the config gives (as the C++ writes them).
  momp_torch.py bench-train --config CONFIG [--set k=v]... --batch B --frames T ... --threads N
      times the config's training step in float32 (momp bench train --torch-python); one JSON line.
  momp_torch.py bench-decode --config CONFIG [--set k=v]... --batch B --frames L ... --threads N [--prefix]
      times greedy decoding of exactly L steps, KV-cached and with --prefix full-prefix
      (momp bench decode --torch-python; docs/benchmarks.md); one JSON line.

Only torch, numpy and PyYAML are needed (Debian: python3-torch python3-numpy python3-yaml).
"""
import argparse
import json
import math
import os
import struct
import sys

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
import yaml

FRAME_SIZE = 151  # 150 joint values + the counter (last)
JOINTS = FRAME_SIZE - 1
LAYER_NORM_EPS = 1e-6  # core/layer_norm.hpp kLayerNormEps, PT's value


# ---------------------------------------------------------------------------------------------
# safetensors (the format core/checkpoint.cpp writes): u64 little-endian header size, a JSON
# header {name: {dtype, shape, data_offsets}, "__metadata__": {...}}, then the raw data.

_DTYPES = {"F32": np.float32, "F64": np.float64, "I32": np.int32, "I64": np.int64, "F16": np.float16}


def read_safetensors(path):
    """Returns ({name: numpy array}, metadata dict)."""
    with open(path, "rb") as f:
        raw = f.read()
    if len(raw) < 8:
        raise ValueError(f"{path}: too short for a safetensors file")
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8:8 + n].decode("utf-8"))
    data = memoryview(raw)[8 + n:]
    meta = header.pop("__metadata__", {}) or {}
    tensors = {}
    for name, e in header.items():
        if e["dtype"] not in _DTYPES:
            raise ValueError(f"{path}: tensor {name} has unsupported dtype {e['dtype']}")
        begin, end = e["data_offsets"]
        arr = np.frombuffer(data[begin:end], dtype=_DTYPES[e["dtype"]]).reshape(e["shape"])
        tensors[name] = arr.copy()
    return tensors, meta


# ---------------------------------------------------------------------------------------------
# Options with the C++ readers' defaults (layers/transformer_encoder.cpp TransformerOptions; the
# heads' and mixture networks' readers are their classes' options() below).

def transformer_options(node):
    node = node or {}
    emb = node.get("embeddings") or {}
    o = dict(num_layers=int(node.get("num_layers", 2)), num_heads=int(node.get("num_heads", 4)),
             hidden_size=int(node.get("hidden_size", 512)), ff_size=int(node.get("ff_size", 2048)),
             dropout=float(node.get("dropout", 0.0)),
             embedding_dropout=float(emb.get("dropout", 0.0)),
             pt_fixed_ff_dropout=bool(node.get("pt_fixed_ff_dropout", False)),
             causal=bool(node.get("causal", False)),
             positional_encoding=bool(node.get("positional_encoding", True)),
             max_len=int(node.get("max_len", 2048)))
    if o["hidden_size"] % o["num_heads"]:
        raise ValueError(f"hidden_size {o['hidden_size']} not divisible by num_heads {o['num_heads']}")
    return o


def check_keys(node, allowed, where):
    """The C++ readers' check_keys: a key not in `allowed` is an error naming the valid ones."""
    unknown = [str(k) for k in node if k not in allowed]
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {', '.join(unknown)}; valid keys here: {', '.join(allowed)}")


def as_map(node, where):
    """A config section: absent gives {}; anything but a map is an error."""
    if node is None:
        return {}
    if not isinstance(node, dict):
        raise ValueError(f"{where}: expected a map, got {node!r}")
    return node


def reject_gone(node, gone, where):
    """Keys of the old config layout, refused with where their setting went."""
    for key, instead in gone.items():
        if key in node:
            raise ValueError(f"{where}.{key} is gone: {instead}")


# ---------------------------------------------------------------------------------------------
# Building blocks

def length_mask(lengths, T):
    """[B, T] bool: position t of sequence b is real (t < lengths[b])."""
    return torch.arange(T, device=lengths.device)[None, :] < lengths[:, None]


def sinusoid_table(max_len, d):
    """PT's table: pe[p, 2i] = sin(p w_i), pe[p, 2i+1] = cos(p w_i), w_i = 10000^(-2i/d)."""
    pos = torch.arange(max_len, dtype=torch.float64)[:, None]
    w = torch.exp(-torch.arange(0, d, 2, dtype=torch.float64) * math.log(10000.0) / d)
    pe = torch.zeros(max_len, d, dtype=torch.float64)
    pe[:, 0::2] = torch.sin(pos * w)
    pe[:, 1::2] = torch.cos(pos * w)[:, : d // 2]
    return pe


class PositionalEncoding(nn.Module):
    def __init__(self, d, max_len):
        super().__init__()
        self.register_buffer("pe", sinusoid_table(max_len, d), persistent=False)

    def forward(self, x, offset=0):
        return x + self.pe[offset: offset + x.shape[1]].to(x.dtype)[None]


class MultiHeadAttention(nn.Module):
    """PT's attention: q, k, v and output Linear(d, d) with bias; q scaled by 1/sqrt(d/h);
    masked scores at -inf before the softmax; rows of padded queries give 0 (PT zeroes their
    attention weights after the softmax)."""

    def __init__(self, d, heads, dropout):
        super().__init__()
        self.heads, self.dh = heads, d // heads
        self.q_layer, self.k_layer, self.v_layer = nn.Linear(d, d), nn.Linear(d, d), nn.Linear(d, d)
        self.output_layer = nn.Linear(d, d)
        self.dropout = nn.Dropout(dropout)

    def forward(self, query, key_value, mask, query_valid=None, cache=None, static_kv=False):
        """mask [B, Tq, Tk] bool (True = may attend); query_valid [B, Tq] bool or None.
        Incremental decoding: `cache` (a dict) keeps the keys and values; key_value holds the
        new rows, appended to the cache (self-attention), or, with static_kv, the memory
        projected once (cross-attention)."""
        B, Tq, d = query.shape
        q = self.q_layer(query).view(B, Tq, self.heads, self.dh).transpose(1, 2) / math.sqrt(self.dh)
        if cache is not None and static_kv and "k" in cache:
            k, v = cache["k"], cache["v"]
        else:
            Tn = key_value.shape[1]
            k = self.k_layer(key_value).view(B, Tn, self.heads, self.dh).transpose(1, 2)
            v = self.v_layer(key_value).view(B, Tn, self.heads, self.dh).transpose(1, 2)
            if cache is not None:
                if not static_kv and "k" in cache:
                    k, v = torch.cat([cache["k"], k], dim=2), torch.cat([cache["v"], v], dim=2)
                cache["k"], cache["v"] = k, v
        scores = (q @ k.transpose(-1, -2)).masked_fill(~mask[:, None], float("-inf"))
        weights = self.dropout(torch.softmax(scores, dim=-1))
        if query_valid is not None:
            weights = weights * query_valid[:, None, :, None].to(weights.dtype)
        ctx = (weights @ v).transpose(1, 2).reshape(B, Tq, d)
        return self.output_layer(ctx)


class FeedForward(nn.Module):
    """x + Dropout(Linear(Dropout(ReLU(Linear(LN(x)))))); PT's quirk: both dropouts at 0.1."""

    def __init__(self, d, ff, dropout, pt_fixed_dropout):
        super().__init__()
        p = 0.1 if pt_fixed_dropout else dropout
        self.layer_norm = nn.LayerNorm(d, eps=LAYER_NORM_EPS)
        self.linear_in, self.linear_out = nn.Linear(d, ff), nn.Linear(ff, d)
        self.activation = nn.ReLU()
        self.dropout = nn.Dropout(p)

    def forward(self, x):
        h = self.dropout(self.activation(self.linear_in(self.layer_norm(x))))
        return x + self.dropout(self.linear_out(h))


class EncoderLayer(nn.Module):
    """Pre-norm: h = x + Dropout(SelfAttn(LN(x))); out = FF(h) (FF has its own LN and residual)."""

    def __init__(self, d, heads, ff, dropout, pt_fixed_ff_dropout=False):
        super().__init__()
        self.layer_norm = nn.LayerNorm(d, eps=LAYER_NORM_EPS)
        self.self_attn = MultiHeadAttention(d, heads, dropout)
        self.feed_forward = FeedForward(d, ff, dropout, pt_fixed_ff_dropout)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x, mask, query_valid, cache=None):
        xn = self.layer_norm(x)
        h = x + self.dropout(self.self_attn(xn, xn, mask, query_valid, cache))
        return self.feed_forward(h)


def cached_causal_mask(B, Tq, offset, device=None):
    """[B, Tq, offset + Tq]: query row t (position offset + t) sees keys 0 .. offset + t."""
    Tk = offset + Tq
    m = torch.arange(Tk, device=device)[None, :] <= offset + torch.arange(Tq, device=device)[:, None]
    return m[None].expand(B, -1, -1)


def self_attention_mask(lengths, T, causal):
    """[B, T, T]: key s < lengths[b] (and s <= t when causal)."""
    mask = length_mask(lengths, T)[:, None, :].expand(-1, T, -1)
    if causal:
        mask = mask & torch.ones(T, T, dtype=torch.bool, device=lengths.device).tril()[None]
    return mask


class TransformerEncoder(nn.Module):
    """Positional encoding (optional), embedding dropout, layers, final LayerNorm."""

    def __init__(self, o):
        super().__init__()
        d = o["hidden_size"]
        self.pe = PositionalEncoding(d, o["max_len"]) if o["positional_encoding"] else None
        self.emb_dropout = nn.Dropout(o["embedding_dropout"])
        self.causal = o["causal"]
        self.layers = nn.ModuleList(EncoderLayer(d, o["num_heads"], o["ff_size"], o["dropout"],
                                                 o["pt_fixed_ff_dropout"]) for _ in range(o["num_layers"]))
        self.layer_norm = nn.LayerNorm(d, eps=LAYER_NORM_EPS)

    def forward(self, x, lengths):
        h = self.emb_dropout(self.pe(x) if self.pe is not None else x)
        mask, valid = self_attention_mask(lengths, x.shape[1], self.causal), length_mask(lengths, x.shape[1])
        for layer in self.layers:
            h = layer(h, mask, valid)
        return self.layer_norm(h)


class DecoderLayer(nn.Module):
    """h1 = x + Dropout(SelfAttn(LN(x))) (causal); h2 = CrossAttn(LN(h1), memory);
    out = FF(Dropout(h2) + h1)."""

    def __init__(self, d, heads, ff, dropout, pt_fixed_ff_dropout):
        super().__init__()
        self.self_norm = nn.LayerNorm(d, eps=LAYER_NORM_EPS)
        self.self_attn = MultiHeadAttention(d, heads, dropout)
        self.cross_norm = nn.LayerNorm(d, eps=LAYER_NORM_EPS)
        self.cross_attn = MultiHeadAttention(d, heads, dropout)
        self.feed_forward = FeedForward(d, ff, dropout, pt_fixed_ff_dropout)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x, memory, self_mask, cross_mask, valid, cache=None):
        xn = self.self_norm(x)
        h1 = x + self.dropout(self.self_attn(xn, xn, self_mask, valid, cache and cache["self"]))
        h2 = self.cross_attn(self.cross_norm(h1), memory, cross_mask, valid, cache and cache["cross"], static_kv=True)
        return self.feed_forward(self.dropout(h2) + h1)


class TransformerDecoder(nn.Module):
    def __init__(self, o):
        super().__init__()
        d = o["hidden_size"]
        self.pe = PositionalEncoding(d, o["max_len"]) if o["positional_encoding"] else None
        self.emb_dropout = nn.Dropout(o["embedding_dropout"])
        self.layers = nn.ModuleList(DecoderLayer(d, o["num_heads"], o["ff_size"], o["dropout"],
                                                 o["pt_fixed_ff_dropout"]) for _ in range(o["num_layers"]))
        self.layer_norm = nn.LayerNorm(d, eps=LAYER_NORM_EPS)

    def forward(self, x, lengths, memory, memory_lengths, caches=None, offset=0):
        """caches (one dict per layer, from new_caches()) and offset: x holds positions
        offset.. of the sequence (incremental decoding; every position real)."""
        B, T, S = x.shape[0], x.shape[1], memory.shape[1]
        h = self.emb_dropout(self.pe(x, offset) if self.pe is not None else x)
        if caches is None:
            self_mask, valid = self_attention_mask(lengths, T, causal=True), length_mask(lengths, T)
        else:
            self_mask, valid = cached_causal_mask(B, T, offset, x.device), None
        cross_mask = length_mask(memory_lengths, S)[:, None, :].expand(-1, T, -1)
        for i, layer in enumerate(self.layers):
            h = layer(h, memory, self_mask, cross_mask, valid, None if caches is None else caches[i])
        return self.layer_norm(h)

    def new_caches(self):
        return [{"self": {}, "cross": {}} for _ in self.layers]


# ---------------------------------------------------------------------------------------------
# Translation network

class TranslationNetwork(nn.Module):
    """Source embedding (padding row 1, not scaled) + encoder; frame embedding Linear(151 -> d)
    + causal decoder. decode() returns r, the decoder's final (layer-normed) state."""

    def __init__(self, mo, src_vocab, padding_index=1):
        super().__init__()
        enc, dec = mo["encoder"], mo["decoder"]
        if enc["hidden_size"] != dec["hidden_size"]:
            raise ValueError("decoder.hidden_size must equal encoder.hidden_size")
        self.hidden_size, self.stack_options = dec["hidden_size"], {"encoder": enc, "decoder": dec}
        self.src_embed = nn.Embedding(src_vocab, enc["hidden_size"], padding_idx=padding_index)
        self.encoder = TransformerEncoder(enc)
        self.trg_embed = nn.Linear(FRAME_SIZE, dec["hidden_size"])
        self.decoder = TransformerDecoder(dec)

    def encode(self, src, src_lengths):
        return self.encoder(self.src_embed(src), src_lengths)

    def decode(self, trg_input, trg_lengths, memory, src_lengths):
        return self.decoder(self.trg_embed(trg_input), trg_lengths, memory, src_lengths)


# ---------------------------------------------------------------------------------------------
# Losses (core/losses.hpp RegNorm::pt, core/ctc.hpp CtcReduction::mean)

def reg_loss_pt(pred, target):
    """PT's RegLoss: MSE over elements with target != 0, mean over all B*T*C, then / B."""
    mask = (target != 0).to(pred.dtype)
    sse = (((pred - target) * mask) ** 2).sum()
    B = pred.shape[0]
    return sse / pred.numel() / B


def ctc_loss_mean(logits, input_lengths, targets, target_lengths, blank=0):
    """Per-sequence NLL / target length, mean over the batch; infeasible alignments give 0."""
    log_probs = F.log_softmax(logits, dim=-1).transpose(0, 1)  # [T, B, V]
    return F.ctc_loss(log_probs, targets, input_lengths, target_lengths, blank=blank,
                      reduction="mean", zero_infinity=True)


def mdn_nll(logits, mean, var, y, valid):
    """Mean over the valid frames of -log sum_n pi_n prod_j N(y_j | mean_nj, var_nj), pi =
    softmax(logits) (Bishop 1994), per frame. logits [B, T, N], mean and var
    [B, T, N, J], y [B, T, J], valid [B, T] bool. log N(y | m, v) = -0.5 ((y - m)^2 / v +
    log(2 pi v)); the sum over n is a log-sum-exp."""
    log_pi = F.log_softmax(logits[valid], dim=-1)  # [V, N]
    m, v = mean[valid], var[valid]  # [V, N, J]
    log_n = -0.5 * ((y[valid][:, None, :] - m) ** 2 / v + torch.log(2.0 * math.pi * v)).sum(dim=-1)
    nll = -torch.logsumexp(log_pi + log_n, dim=-1)  # [V]
    if nll.numel() == 0:
        return logits.sum() * 0
    return nll.sum() / nll.numel()


# ---------------------------------------------------------------------------------------------
# Mixture networks (an expert or the gating network of motion_primitives; docs/moe.md). Each:
# options(node, where) -> dict (the C++ reader's keys and defaults), __init__(in_size,
# out_size, o), forward(r, lengths, cache=None, offset=0) -> [B, T, out_size] (cache from
# new_cache(): incremental decoding, r holds the new positions), random_settings(o).

class CausalTransformerNet(nn.Module):
    """Input Linear, (optional PE), causal pre-norm encoder layers (no embedding dropout), final
    LayerNorm, output Linear: position t sees r_0..r_t."""

    @staticmethod
    def options(node, where):
        check_keys(node, ["type", "hidden_size", "num_layers", "num_heads", "ff_size", "dropout",
                          "positional_encoding", "max_len"], where)
        o = dict(hidden_size=int(node.get("hidden_size", 128)), num_layers=int(node.get("num_layers", 2)),
                 num_heads=int(node.get("num_heads", 2)), ff_size=int(node.get("ff_size", 512)),
                 dropout=float(node.get("dropout", 0.0)),
                 positional_encoding=bool(node.get("positional_encoding", False)),
                 max_len=int(node.get("max_len", 2048)))
        if o["hidden_size"] % o["num_heads"]:
            raise ValueError(f"{where}: hidden_size {o['hidden_size']} not divisible by num_heads {o['num_heads']}")
        return o

    @staticmethod
    def random_settings(o, where):
        return [f"{where}.dropout"] if o["dropout"] != 0 else []

    def __init__(self, in_size, out_size, o):
        super().__init__()
        d = o["hidden_size"]
        self.input_layer = nn.Linear(in_size, d)
        self.pe = PositionalEncoding(d, o["max_len"]) if o["positional_encoding"] else None
        self.layers = nn.ModuleList(EncoderLayer(d, o["num_heads"], o["ff_size"], o["dropout"])
                                    for _ in range(o["num_layers"]))
        self.layer_norm = nn.LayerNorm(d, eps=LAYER_NORM_EPS)
        self.output_layer = nn.Linear(d, out_size)

    def forward(self, r, lengths, cache=None, offset=0):
        h = self.input_layer(r)
        if self.pe is not None:
            h = self.pe(h, offset)
        if cache is None:
            mask, valid = self_attention_mask(lengths, r.shape[1], causal=True), length_mask(lengths, r.shape[1])
        else:
            mask, valid = cached_causal_mask(r.shape[0], r.shape[1], offset, r.device), None
        for i, layer in enumerate(self.layers):
            h = layer(h, mask, valid, None if cache is None else cache[i])
        return self.output_layer(self.layer_norm(h))

    def new_cache(self):
        return [{} for _ in self.layers]


class MlpNet(nn.Module):
    """Frame by frame: linear_out(dropout(relu(linear_in(r_t)))). No attention, no layer norm,
    nothing cached."""

    @staticmethod
    def options(node, where):
        check_keys(node, ["type", "hidden_size", "dropout"], where)
        o = dict(hidden_size=int(node.get("hidden_size", 256)), dropout=float(node.get("dropout", 0.0)))
        if o["hidden_size"] < 1:
            raise ValueError(f"{where}.hidden_size must be positive")
        return o

    @staticmethod
    def random_settings(o, where):
        return [f"{where}.dropout"] if o["dropout"] != 0 else []

    def __init__(self, in_size, out_size, o):
        super().__init__()
        self.linear_in = nn.Linear(in_size, o["hidden_size"])
        self.activation = nn.ReLU()  # `activation`: the check swaps it for KinkReLU
        self.dropout = nn.Dropout(o["dropout"])
        self.linear_out = nn.Linear(o["hidden_size"], out_size)

    def forward(self, r, lengths, cache=None, offset=0):
        return self.linear_out(self.dropout(self.activation(self.linear_in(r))))

    def new_cache(self):
        return None


MIXTURE_NETS = {"causal_transformer": CausalTransformerNet, "mlp": MlpNet}


def mixture_net_options(node, where):
    """(class, options) of a mixture network section; `type` defaults to causal_transformer."""
    node = as_map(node, where)
    kind = node.get("type", "causal_transformer")
    if kind not in MIXTURE_NETS:
        raise ValueError(f"{where}.type {kind!r}: choices {', '.join(MIXTURE_NETS)}")
    return MIXTURE_NETS[kind], MIXTURE_NETS[kind].options(node, where)


# ---------------------------------------------------------------------------------------------
# Pose heads: r [B, T, d] -> frames [B, T, 151]. Each: type_name, loss_terms, options(node,
# where), __init__(o, d), forward(r, lengths, cache=None, offset=0, guide=None) -> {"frames":
# ..., head-specific outputs}, losses(out, target, lengths) -> {term: value}, new_cache(),
# random_settings(where), stacked (children stored stacked in the checkpoint). lengths may be
# None in decoding (every position real); cache/offset: incremental decoding, r holds the new
# positions; guide (decoding only): the C++ frames, to follow where float32 could have chosen
# either way (MdnHead).

class PoseHead(nn.Module):
    stacked = ()  # child modules whose parameters the checkpoint stores with a leading group dim

    def new_cache(self):
        return None

    def random_settings(self, where):
        return []


class LinearHead(PoseHead):
    """PT's output layer: frames = r W^T, W [151, d], no bias. Loss: PT's MSE on the frames."""
    type_name, loss_terms = "linear", ("regression",)

    @staticmethod
    def options(node, where):
        check_keys(node, ["type"], where)
        return {}

    def __init__(self, o, d):
        super().__init__()
        self.weight = nn.Parameter(torch.zeros(FRAME_SIZE, d))

    def forward(self, r, lengths=None, cache=None, offset=0, guide=None):
        return {"frames": F.linear(r, self.weight)}

    def losses(self, out, target, lengths):
        return {"regression": reg_loss_pt(out["frames"], target)}


class MotionPrimitivesHead(PoseHead):
    """K experts over r, blended per frame by alpha = softmax(gating(r)) (Mixed SIGNals eq. 6;
    docs/moe.md), with epsilon: by (1 - eps) alpha + eps / K_active over the unmasked experts.
    Losses: PT's MSE on the blended frames, L_B and L_V on alpha from the gating network on
    r.detach() (they regularise the gating network alone)."""
    type_name, loss_terms = "motion_primitives", ("regression", "balance", "variance")
    stacked = ("experts", "gating")

    @staticmethod
    def options(node, where):
        reject_gone(node, {"input_size": "the input size is the decoder's hidden_size",
                           "lambda_balance": "loss weights come with the trainer (the dump's meta.json loss_weights)",
                           "lambda_variance": "loss weights come with the trainer (the dump's meta.json loss_weights)"},
                    where)
        check_keys(node, ["type", "num_experts", "mode", "epsilon", "masked_experts", "literal_eq9_eq10",
                          "gating_group", "expert", "gating"], where)
        o = dict(num_experts=int(node.get("num_experts", 8)), mode=str(node.get("mode", "blend")),
                 epsilon=float(node.get("epsilon", 0.0)),
                 masked_experts=[int(k) for k in (node.get("masked_experts") or [])],
                 literal_eq9_eq10=bool(node.get("literal_eq9_eq10", False)),
                 gating_group=str(node.get("gating_group", "gating")))  # a parameter group name: no math
        K = o["num_experts"]
        if K < 1:
            raise ValueError(f"{where}.num_experts must be at least 1")
        if o["mode"] not in ("blend", "sample", "argmax"):
            raise ValueError(f"{where}.mode {o['mode']!r}: choices blend, sample, argmax")
        if not 0.0 <= o["epsilon"] <= 1.0:
            raise ValueError(f"{where}.epsilon must be in [0, 1]")
        if any(k < 0 or k >= K for k in o["masked_experts"]) or len(set(o["masked_experts"])) >= K:
            raise ValueError(f"{where}.masked_experts {o['masked_experts']}: indices in [0, {K}), one must stay active")
        o["expert"] = mixture_net_options(node.get("expert"), f"{where}.expert")
        o["gating"] = mixture_net_options(node.get("gating"), f"{where}.gating")
        return o

    def __init__(self, o, d):
        super().__init__()
        self.o = o
        K = o["num_experts"]
        (ecls, eo), (gcls, go) = o["expert"], o["gating"]
        self.experts = nn.ModuleList(ecls(d, FRAME_SIZE, eo) for _ in range(K))
        self.gating = gcls(d, K, go)

    def random_settings(self, where):
        (ecls, eo), (gcls, go) = self.o["expert"], self.o["gating"]
        bad = ecls.random_settings(eo, f"{where}.expert") + gcls.random_settings(go, f"{where}.gating")
        return bad + ([f"{where}.mode (must be blend)"] if self.o["mode"] != "blend" else [])

    def gate(self, r, lengths, cache=None, offset=0):
        """alpha = softmax(gating(r)) with the masked experts' logits at -1e30 (alpha exactly 0)."""
        logits = self.gating(r, lengths, cache, offset)  # [B, T, K]
        if self.o["masked_experts"]:
            logits = logits.masked_fill(self.masked(logits.device), -1e30)  # the C++ value
        return torch.softmax(logits, dim=-1)

    def masked(self, device):
        m = torch.zeros(self.o["num_experts"], dtype=torch.bool, device=device)
        m[self.o["masked_experts"]] = True
        return m

    def forward(self, r, lengths=None, cache=None, offset=0, guide=None):
        if cache is None:
            cache = {"experts": [None] * len(self.experts), "gating": None}
        ye = torch.stack([e(r, lengths, c, offset) for e, c in zip(self.experts, cache["experts"])], dim=2)
        alpha = self.gate(r, lengths, cache["gating"], offset)
        out = {"alpha": alpha, "experts": ye}
        if self.o["mode"] == "blend":
            eps, w = self.o["epsilon"], alpha
            if eps > 0:  # (1 - eps) alpha + eps / K_active on the unmasked experts, 0 on the masked
                active = ~self.masked(alpha.device)
                w = torch.where(active, (1 - eps) * alpha + eps / int(active.sum()), torch.zeros_like(alpha))
            out["frames"] = (w[..., None] * ye).sum(dim=2)
            # L_B and L_V regularise the gating network only: their alpha comes from a pass on
            # r.detach(), so they never reach the translation network (the frames keep the pass
            # on r, whose gradient reaches r). layers/motion_primitives.cpp, forward().
            if r.requires_grad and torch.is_grad_enabled():
                out["alpha_regularised"] = self.gate(r.detach(), lengths)
        elif self.o["mode"] == "argmax":
            out["frames"] = ye.gather(2, alpha.argmax(-1)[..., None, None].expand(-1, -1, 1, ye.shape[-1])).squeeze(2)
        else:
            raise ValueError("mixture mode sample is random: the peer implements blend and argmax")
        return out

    def new_cache(self):
        return {"experts": [e.new_cache() for e in self.experts], "gating": self.gating.new_cache()}

    def losses(self, out, target, lengths):
        lb, lv = self.gate_losses(out.get("alpha_regularised", out["alpha"]), lengths)
        return {"regression": reg_loss_pt(out["frames"], target), "balance": lb, "variance": lv}

    def gate_losses(self, alpha, lengths):
        """(L_B, L_V) over the valid frames (docs/moe.md, layers/motion_primitives.cpp
        gate_losses, kernels/moe.cl alpha_losses_forward). Default: L_B = (1/K) sum_k
        (mean_u alpha_u^k - 1/K)^2, L_V = -(1/N) sum_u var_k(alpha_u) (population). Literal
        Mixed SIGNals eq. 9/10: L_B = sum_u (1/K) sum_k (alpha_u^k - 1/K)^2, L_V = -sum_u
        var_k(alpha_u) (they cancel)."""
        K = alpha.shape[-1]
        a = alpha[length_mask(lengths, alpha.shape[1])]  # [N, K] valid frames
        var = a.var(dim=-1, unbiased=False)
        if self.o["literal_eq9_eq10"]:
            return ((a - 1.0 / K) ** 2).mean(dim=-1).sum(), -var.sum()
        if a.shape[0] == 0:
            return alpha.sum() * 0, alpha.sum() * 0
        return ((a.mean(dim=0) - 1.0 / K) ** 2).mean(), -var.mean()


class MdnHead(PoseHead):
    """A mixture density network on r (Bishop 1994) for the J = 150 joint values, N components
    with diagonal Gaussians: logits Linear(d -> N), mean Linear(d -> N J), log_var
    Linear(d -> N J) (var = exp(log_var) + var_floor; component n at [n J, (n+1) J)), and the
    counter regressed by Linear(d -> 1). Frames = [mean of the component with the largest logit
    (ties: the lowest index), counter]. Losses: mdn_nll on the joints, PT's MSE on the counter."""
    type_name, loss_terms = "mdn", ("mdn_nll", "regression")

    @staticmethod
    def options(node, where):
        check_keys(node, ["type", "num_components", "var_floor"], where)
        o = dict(num_components=int(node.get("num_components", 5)), var_floor=float(node.get("var_floor", 1e-4)))
        if o["num_components"] < 1:
            raise ValueError(f"{where}.num_components must be at least 1")
        if not o["var_floor"] >= 0:
            raise ValueError(f"{where}.var_floor must be >= 0")
        return o

    def __init__(self, o, d):
        super().__init__()
        self.N, self.var_floor = o["num_components"], o["var_floor"]
        self.logits = nn.Linear(d, self.N)
        self.mean = nn.Linear(d, self.N * JOINTS)
        self.log_var = nn.Linear(d, self.N * JOINTS)
        self.counter = nn.Linear(d, 1)
        # The component choice is an argmax: where the two largest logits are within
        # tie * max|logits| (float32 round-off may order them either way), the check takes
        # either choice as right (frames_alt, the guide). 0: exact argmax only.
        self.tie, self.ambiguous = 0.0, 0

    def forward(self, r, lengths=None, cache=None, offset=0, guide=None):
        B, T = r.shape[0], r.shape[1]
        logits = self.logits(r)
        mean = self.mean(r).view(B, T, self.N, JOINTS)
        var = (torch.exp(self.log_var(r)) + self.var_floor).view(B, T, self.N, JOINTS)
        counter = self.counter(r)
        out = {"mdn_logits": logits, "mdn_mean": mean, "mdn_var": var, "counter": counter}
        out["frames"], alt = self.select(logits, mean, counter, guide)
        if alt is not None:
            out["frames_alt"] = alt
        return out

    def select(self, logits, mean, counter, guide=None):
        """(frames, frames_alt or None): frames from the first largest logit; frames_alt the
        runner-up component where the choice is within the tie (else the same)."""
        pick = lambda idx: mean.gather(2, idx[..., None, None].expand(-1, -1, 1, JOINTS)).squeeze(2)
        best = logits.argmax(dim=-1)  # the first maximal value: the lowest index on ties
        frames = torch.cat([pick(best), counter], dim=-1)
        if self.tie <= 0 or self.N == 1:
            return frames, None
        top = logits.gather(-1, best[..., None]).squeeze(-1)
        second = logits.scatter(-1, best[..., None], float("-inf")).argmax(dim=-1)
        gap = top - logits.gather(-1, second[..., None]).squeeze(-1)
        ambiguous = gap <= self.tie * float(logits.detach().abs().max())
        if not bool(ambiguous.any()):
            return frames, None
        self.ambiguous += int(ambiguous.sum())
        alt = torch.cat([pick(torch.where(ambiguous, second, best)), counter], dim=-1)
        if guide is not None:  # follow the C++ choice where either was float32 round-off
            closer = ((alt - guide) ** 2).sum(-1) < ((frames - guide) ** 2).sum(-1)
            frames, alt = torch.where(closer[..., None], alt, frames), torch.where(closer[..., None], frames, alt)
        return frames, alt

    def losses(self, out, target, lengths):
        valid = length_mask(lengths, target.shape[1])
        return {"mdn_nll": mdn_nll(out["mdn_logits"], out["mdn_mean"], out["mdn_var"], target[..., :JOINTS], valid),
                "regression": reg_loss_pt(out["counter"], target[..., JOINTS:])}


POSE_HEADS = {c.type_name: c for c in (LinearHead, MotionPrimitivesHead, MdnHead)}


# ---------------------------------------------------------------------------------------------
# Aux heads: r -> outputs and loss terms besides the pose.

class CtcHead(nn.Linear):
    """Linear(d -> gloss vocabulary) with bias on r; the CTC translation loss (mean
    reduction) over the T_b valid frames against the cleaned glosses."""
    type_name, loss_terms = "ctc", ("ctc",)

    @staticmethod
    def options(node, where):
        check_keys(node, ["type"], where)
        return {}

    def __init__(self, o, d, gloss_vocab):
        if gloss_vocab <= 0:
            raise ValueError("aux_head ctc needs gloss data (the gloss vocabulary is empty): "
                             "pass --gloss-vocab, or set aux_head: none")
        super().__init__(d, gloss_vocab)

    def outputs(self, r):
        return {"ctc_logits": self(r)}

    def losses(self, out, batch):
        return {"ctc": ctc_loss_mean(out["ctc_logits"], batch["trg_lengths"], batch["gloss"],
                                     batch["gloss_lengths"], blank=batch["gloss_blank"])}


AUX_HEADS = {c.type_name: c for c in (CtcHead,)}


# ---------------------------------------------------------------------------------------------
# Models

# model.type: (pose_head default, aux_head default); a pose_head of None must be given.
MODEL_PRESETS = {
    "progressive_transformer": ({"type": "linear"}, None),
    "momp": ({"type": "motion_primitives"}, {"type": "ctc"}),
    "pose_model": (None, None),
}


def model_options(node):
    """The `model:` section resolved: the stacks' options and (class, options) of each head."""
    node = as_map(node, "model")
    reject_gone(node, {"ctc_head": "use model.aux_head ({type: ctc} or none)",
                       "mixture": "use model.pose_head ({type: motion_primitives, ...})"}, "model")
    check_keys(node, ["type", "encoder", "decoder", "gaussian_noise", "noise_rate", "pose_head", "aux_head"], "model")
    kind = node.get("type")
    if kind not in MODEL_PRESETS:
        raise ValueError(f"model.type {kind!r}: choices {', '.join(MODEL_PRESETS)}")
    for key, cls in (("encoder", "transformer_encoder"), ("decoder", "transformer_decoder")):
        t = as_map(node.get(key), f"model.{key}").get("type", cls)
        if t != cls:
            raise ValueError(f"model.{key}.type {t}: the peer implements {cls} only")
    pose_default, aux_default = MODEL_PRESETS[kind]

    if "pose_head" in node and node["pose_head"] is None:
        raise ValueError("model.pose_head: empty (give a map with a type)")
    pose = node.get("pose_head", pose_default)
    if pose is None:
        raise ValueError(f"model.pose_head: required for type {kind}")
    pose = as_map(pose, "model.pose_head")
    ptype = pose.get("type", (pose_default or {}).get("type"))
    if ptype not in POSE_HEADS:
        raise ValueError(f"model.pose_head.type {ptype!r}: choices {', '.join(POSE_HEADS)}")

    if "aux_head" in node and node["aux_head"] is None:
        raise ValueError("model.aux_head: empty (write none or {type: ctc})")
    aux = node.get("aux_head", aux_default)
    if aux == "none":
        aux = None
    if aux is not None:
        aux = as_map(aux, "model.aux_head")
        if aux.get("type") not in AUX_HEADS:
            raise ValueError(f"model.aux_head.type {aux.get('type')!r}: choices none, {', '.join(AUX_HEADS)}")
    return dict(type=kind, encoder=transformer_options(node.get("encoder")),
                decoder=transformer_options(node.get("decoder")),
                gaussian_noise=bool(node.get("gaussian_noise", False)),
                pose_head=(POSE_HEADS[ptype], POSE_HEADS[ptype].options(pose, "model.pose_head")),
                aux_head=None if aux is None else
                (AUX_HEADS[aux["type"]], AUX_HEADS[aux["type"]].options(aux, "model.aux_head")))


class SignModel(TranslationNetwork):
    """The translation network, its pose head on r and an optional aux head on r."""

    def __init__(self, mo, src_vocab, gloss_vocab=0):
        super().__init__(mo, src_vocab)
        self.model_type, self.gaussian_noise = mo["type"], mo["gaussian_noise"]
        pcls, po = mo["pose_head"]
        self.pose_head = pcls(po, self.hidden_size)
        self.aux_head = None if mo["aux_head"] is None else mo["aux_head"][0](mo["aux_head"][1], self.hidden_size, gloss_vocab)

    def forward(self, src, src_lengths, trg_input, trg_lengths):
        """Inputs 0..T-1 -> r and the pose head's outputs for frames 1..T (`frames` [B, T, 151])."""
        memory = self.encode(src, src_lengths)
        r = self.decode(trg_input, trg_lengths, memory, src_lengths)
        out = {"r": r, **self.pose_head(r, trg_lengths)}
        if self.aux_head is not None:
            out.update(self.aux_head.outputs(r))
        return out

    def loss_terms(self):
        return self.pose_head.loss_terms + (() if self.aux_head is None else self.aux_head.loss_terms)

    def losses(self, out, target, batch):
        """{term: value}: the pose head's terms on (frames 1..T, batch trg_lengths), the aux head's."""
        terms = self.pose_head.losses(out, target, batch["trg_lengths"])
        if self.aux_head is not None:
            terms.update(self.aux_head.losses(out, batch))
        return terms

    def random_settings(self):
        """The settings that would make the C++ training path random."""
        bad = [f"{s}.{k}" for s, o in self.stack_options.items() for k in ("dropout", "embedding_dropout") if o[k] != 0]
        bad += [f"{s}.pt_fixed_ff_dropout" for s, o in self.stack_options.items() if o["pt_fixed_ff_dropout"]]
        bad += self.pose_head.random_settings("pose_head")
        return bad + (["gaussian_noise"] if self.gaussian_noise else [])


def build_model(cfg, src_vocab, gloss_vocab):
    return SignModel(model_options(cfg["model"]), src_vocab, gloss_vocab)


# ---------------------------------------------------------------------------------------------
# Checkpoint mapping

def checkpoint_layout(model):
    """{checkpoint tensor name: (torch parameter names, stacked)}. A pose head's `stacked`
    children are stored with a leading group dimension: a ModuleList (the experts) stacked
    over its K members, a single network (the gating) as one group; stacked=False: one
    parameter, same shape."""
    layout = {}
    head = model.pose_head
    for name, _ in model.named_parameters():
        parts = name.split(".")
        if parts[0] == "pose_head" and len(parts) > 2 and parts[1] in head.stacked:
            child = getattr(head, parts[1])
            if isinstance(child, nn.ModuleList):
                key, index = "model.pose_head." + parts[1] + "." + ".".join(parts[3:]), int(parts[2])
            else:
                key, index = "model." + name, 0
            names = layout.setdefault(key, ([], True))[0]
            names.extend([None] * (index + 1 - len(names)))
            names[index] = name
        else:
            layout["model." + name] = ([name], False)
    return layout


def load_checkpoint(model, path):
    tensors, _ = read_safetensors(path)
    params, layout = dict(model.named_parameters()), checkpoint_layout(model)
    used, errors = set(), []
    for src, (names, stacked) in layout.items():
        if src not in tensors:
            errors.append(f"torch parameter(s) {', '.join(names[:2])}{' ...' if len(names) > 2 else ''} "
                          f"{tuple(params[names[0]].shape)}: no tensor {src} in {path}")
            continue
        value = tensors[src]
        if stacked and (value.ndim == 0 or value.shape[0] != len(names)):
            what = "stacked experts" if len(names) > 1 else "groups, expected 1 (one gating network)"
            errors.append(f"{src}: leading dimension {value.shape[0] if value.ndim else '-'}, "
                          f"the config has {len(names)} {what}")
            continue
        for index, name in enumerate(names):
            v = value[index] if stacked else value
            if tuple(v.shape) != tuple(params[name].shape):
                errors.append(f"{src}{f'[{index}]' if stacked else ''}: shape {tuple(v.shape)}, "
                              f"torch parameter {name} has {tuple(params[name].shape)}")
                continue
            with torch.no_grad():
                params[name].copy_(torch.from_numpy(np.ascontiguousarray(v)).to(params[name].dtype))
        used.add(src)
    model_names = {n for n in tensors if n.startswith("model.")}
    for n in sorted(model_names - used):
        if n not in layout:
            errors.append(f"checkpoint tensor {n} {tuple(tensors[n].shape)} is used by no torch parameter")
    # Optimiser moments: one per model tensor, same shape (they are not model state).
    for n, v in tensors.items():
        if n.startswith("optim."):
            parts = n.split(".")
            target = "model." + ".".join(parts[3:])
            if parts[2] not in ("m", "v") or target not in tensors or tensors[target].shape != v.shape:
                errors.append(f"checkpoint tensor {n} {v.shape} matches no model tensor")
        elif not n.startswith("model."):
            errors.append(f"checkpoint tensor {n}: neither model.* nor optim.*")
    if errors:
        raise SystemExit("checkpoint mismatch:\n  " + "\n  ".join(errors))
    return sorted(model_names)


def checkpoint_shapes(model):
    """{checkpoint tensor name: shape} as the C++ writes them."""
    params = dict(model.named_parameters())
    return {src: ((len(names),) if stacked else ()) + tuple(params[names[0]].shape)
            for src, (names, stacked) in checkpoint_layout(model).items()}


def stacked_grad(model, ckpt_name, layout=None):
    """The torch gradient laid out like checkpoint tensor ckpt_name (experts stacked)."""
    names, stacked = (layout or checkpoint_layout(model))[ckpt_name]
    params = dict(model.named_parameters())
    return torch.stack([params[n].grad for n in names]) if stacked else params[names[0]].grad


# ---------------------------------------------------------------------------------------------
# Greedy decode, free timing: the predicted frame, counter included, is the next input.

@torch.no_grad()
def greedy_decode(model, src, src_lengths, first_frame, steps, guide=None, counters=None):
    """Free-running greedy decode with per-layer key/value caches: [B, steps + 1, 151].
    guide [B, >= steps + 1, 151] or None: see PoseHead (the pose head's tie-breaks only).
    counters [B, >= steps] or None: gt timing, the input frame of step i gets counter
    counters[:, i] (PT's search.py; the stored frames keep their predicted counters)."""
    memory = model.encode(src, src_lengths)
    dec_caches, head_cache = model.decoder.new_caches(), model.pose_head.new_cache()
    frames = [first_frame[:, None, :]]
    for i in range(steps):
        x = frames[-1] if counters is None else torch.cat([frames[-1][..., :-1], counters[:, i, None, None]], dim=-1)
        r = model.decoder(model.trg_embed(x), None, memory, src_lengths, dec_caches, offset=i)
        g = None if guide is None else guide[:, i + 1: i + 2]
        frames.append(model.pose_head(r, None, head_cache, offset=i, guide=g)["frames"])
    return torch.cat(frames, dim=1)


@torch.no_grad()
def greedy_decode_prefix(model, src, src_lengths, first_frame, steps, guide=None, counters=None):
    """The same by PT's search.py way: the whole prefix recomputed at every step (O(L^2)).
    counters: as greedy_decode's; PT overwrites the counter of the prefix's last frame in place
    (ys[:, -1, -1] = trg_input[:, i, -1]), so the earlier inputs keep theirs and so do the
    returned frames but the last."""
    frames = first_frame[:, None, :]
    if counters is not None:
        frames = frames.clone()
    memory = model.encode(src, src_lengths)
    for i in range(steps):
        if counters is not None:
            frames[:, -1, -1] = counters[:, i]
        lengths = torch.full((src.shape[0],), i + 1, dtype=torch.long)
        g = None if guide is None else guide[:, 1: i + 2]
        y = model.pose_head(model.decode(frames, lengths, memory, src_lengths), lengths, guide=g)["frames"]
        frames = torch.cat([frames, y[:, -1:]], dim=1)
    return frames


# ---------------------------------------------------------------------------------------------
# The check

class KinkReLU(nn.Module):
    """ReLU whose derivative is `derivative` (0 or 1) where |z| <= rel * max|z| (the inputs
    whose sign float32 round-off may flip); the forward value is ReLU's. Counts them."""

    class _Fn(torch.autograd.Function):
        @staticmethod
        def forward(ctx, z, delta, derivative):
            ambiguous = z.abs() <= delta
            ctx.save_for_backward((z > 0) & ~ambiguous, ambiguous)
            ctx.derivative = derivative
            return F.relu(z)

        @staticmethod
        def backward(ctx, g):
            on, ambiguous = ctx.saved_tensors
            return g * on.to(g.dtype) + g * ambiguous.to(g.dtype) * ctx.derivative, None, None

    def __init__(self, rel, derivative, counter):
        super().__init__()
        self.rel, self.derivative, self.counter = rel, derivative, counter

    def forward(self, z):
        delta = self.rel * float(z.detach().abs().max())
        self.counter[0] += int((z.detach().abs() <= delta).sum())
        return KinkReLU._Fn.apply(z, delta, self.derivative)


class Report:
    def __init__(self, tol):
        self.tol, self.failures, self.worst = tol, [], {}

    def compare(self, kind, name, ours, ref, floor=0.0, note="", span=()):
        """ours: the C++ float32 values; ref: the torch float64 values. The error is
        max|ours - ref| / max(max|ref|, floor); with `span` (more torch references) the distance
        of ours from the elementwise interval spanned by ref and span."""
        a, b = np.asarray(ours, dtype=np.float64), np.asarray(ref, dtype=np.float64)
        if a.shape != b.shape:
            self.failures.append(f"{kind} {name}: shape {a.shape} vs torch {b.shape}")
            print(f"FAIL {kind:8s} {name}: shape {a.shape} vs torch {b.shape}")
            return float("inf")
        if not np.all(np.isfinite(a)) or not np.all(np.isfinite(b)):
            self.failures.append(f"{kind} {name}: non-finite values")
            print(f"FAIL {kind:8s} {name}: non-finite values")
            return float("inf")
        if span and a.size:
            lo = np.minimum.reduce([b] + [np.asarray(x, np.float64) for x in span])
            hi = np.maximum.reduce([b] + [np.asarray(x, np.float64) for x in span])
            plain = float(np.max(np.abs(a - b)))
            diff = float(np.max(np.maximum(0.0, np.maximum(lo - a, a - hi))))
            if plain > diff:
                note += f" [plain rel {plain / max(float(np.max(np.abs(b))), floor, 1e-30):.3e}: ReLU kink]"
        else:
            diff = float(np.max(np.abs(a - b))) if a.size else 0.0
        scale = float(np.max(np.abs(b))) if b.size else 0.0
        rel = diff / max(scale, floor, 1e-30) if diff > 0 else 0.0
        ok = rel <= self.tol
        if kind not in self.worst or rel > self.worst[kind][0]:
            self.worst[kind] = (rel, name)
        if not ok:
            self.failures.append(f"{kind} {name}: relative error {rel:.3e} > {self.tol:g}")
        print(f"{'ok  ' if ok else 'FAIL'} {kind:8s} {name}: rel {rel:.3e} (max|diff| {diff:.3e}, "
              f"max|torch| {scale:.3e}){note}")
        return rel


def check_data(cfg, frames, frame_lengths, report):
    """The dump's frames against the sample's .skels files read here (value + 1e-8 as PT's data.py;
    every skip_frames-th frame), in split order train, dev, test."""
    data = cfg.get("data") or {}
    skip = int(data.get("skip_frames", 1))
    seqs = []
    for split in ("train", "dev", "test"):
        path = f"{data[split]}.{data.get('trg', 'skels')}"
        if not os.path.exists(path):
            print(f"note: {path} missing, data check skipped")
            return
        with open(path) as f:
            for line in f:
                v = np.array(line.split(), dtype=np.float64)
                if v.size <= 1:
                    continue
                seqs.append((v.reshape(-1, FRAME_SIZE) + 1e-8)[::skip])
    if len(seqs) != frames.shape[0]:
        report.failures.append(f"data: {len(seqs)} sequences in the files, {frames.shape[0]} in the dump")
        print(f"FAIL data: {len(seqs)} sequences in the files, {frames.shape[0]} in the dump")
        return
    lengths_ok = all(int(frame_lengths[b]) == seqs[b].shape[0] for b in range(len(seqs)))
    if not lengths_ok:
        report.failures.append("data: frame counts differ from the .skels files")
        print("FAIL data: frame counts differ from the .skels files")
        return
    ref = np.zeros_like(frames, dtype=np.float64)
    for b, s in enumerate(seqs):
        ref[b, : s.shape[0]] = s
    report.compare("data", "batch.frames vs .skels", frames, ref.astype(np.float32))


# Forward outputs the dump may carry (diagnostics: they locate a mismatch), compared on the
# valid positions as [B, T, values per frame]: r (the decoder's state), frames (the pose
# head's), alpha (motion_primitives); the rest only where a dump has them.
FORWARD_NAMES = ("r", "frames", "alpha", "experts", "ctc_logits", "mdn_logits", "mdn_mean", "mdn_var", "counter")


def loss_weights(meta, terms):
    """meta.json `loss_weights` {term: weight}: exactly one weight per loss term of the model."""
    if "loss_weights" not in meta:
        old = [k for k in ("lambda_T", "lambda_A") if k in meta]
        raise SystemExit("meta.json has no loss_weights {term: weight}" +
                         (f" (it has the old {', '.join(old)})" if old else ""))
    w = {str(k): float(v) for k, v in meta["loss_weights"].items()}
    missing, extra = [t for t in terms if t not in w], sorted(set(w) - set(terms))
    if missing or extra:
        raise SystemExit(f"meta.json loss_weights {w}: the model's loss terms are {', '.join(terms)}" +
                         (f"; no weight for {', '.join(missing)}" if missing else "") +
                         (f"; {', '.join(extra)} is no term of this model" if extra else ""))
    return w


def cmd_check(args):
    torch.set_grad_enabled(True)
    with open(args.config) as f:
        cfg = yaml.safe_load(f)
    with open(os.path.join(args.dump, "meta.json")) as f:
        meta = json.load(f)
    dump, _ = read_safetensors(os.path.join(args.dump, "dump.safetensors"))
    dtype = torch.float64 if args.dtype == "float64" else torch.float32
    torch.manual_seed(0)

    src_vocab, gloss_vocab = int(meta["src_vocab"]), int(meta.get("gloss_vocab", 0))
    model = build_model(cfg, src_vocab, gloss_vocab).to(dtype)
    head, aux = model.pose_head, model.aux_head
    for key, ours in (("model", model.model_type), ("pose_head", head.type_name)):
        if meta.get(key) != ours:
            raise SystemExit(f"meta.json {key} {meta.get(key)!r}, the config gives {ours!r}")
    # Everything random must be off: the C++ ran the training path with these values.
    bad = model.random_settings()
    if bad:
        raise SystemExit("check needs a deterministic config; these are on: " + ", ".join(bad))
    terms = model.loss_terms()
    weights = loss_weights(meta, terms)

    names = load_checkpoint(model, os.path.join(args.dump, "model.safetensors"))
    layout = checkpoint_layout(model)
    n_params = sum(p.numel() for p in model.parameters())
    print(f"model {model.model_type} (pose head {head.type_name}, aux head "
          f"{'none' if aux is None else aux.type_name}): {len(names)} checkpoint tensors, {n_params} parameters, "
          f"vocabularies source {src_vocab}, gloss {gloss_vocab}; compute in {args.dtype}")
    print("total = " + " + ".join(f"{weights[t]:g} * {t}" for t in terms))
    model.train()  # the C++ training path; every dropout is 0 (checked above)
    if isinstance(head, MdnHead):
        head.tie = args.kink  # the component argmax: near-ties count as either choice

    as_long = lambda n: torch.from_numpy(dump[n].astype(np.int64))
    frames = torch.from_numpy(dump["batch.frames"]).to(dtype)
    frame_lengths = as_long("batch.frame_lengths")
    src, src_lengths = as_long("batch.src"), as_long("batch.src_lengths")
    trg_input, target = frames[:, :-1], frames[:, 1:]  # position t predicts frame t+1
    trg_lengths = frame_lengths - 1
    batch = {"trg_lengths": trg_lengths, "gloss_blank": int(meta.get("gloss_blank", 0))}
    if aux is not None:
        batch.update(gloss=as_long("batch.gloss"), gloss_lengths=as_long("batch.gloss_lengths"))

    report = Report(args.tol)
    check_data(cfg, dump["batch.frames"], dump["batch.frame_lengths"], report)

    def forward_losses():
        out = model(src, src_lengths, trg_input, trg_lengths)
        losses = model.losses(out, target, batch)
        losses["total"] = sum(weights[t] * losses[t] for t in terms)
        model.zero_grad()
        losses["total"].backward()
        return out, losses

    def grads():
        return {n: stacked_grad(model, n, layout).detach().numpy().copy() for n in names}

    out, losses = forward_losses()
    # ReLU inputs within float32 round-off of 0 may take the other branch on the C++ side, which
    # moves that unit's gradient by a whole term (measured: 5e-4 relative on a linear_in row
    # whose pre-activation was 2e-7). Gradients are therefore also computed with the ReLU
    # derivative of every such input forced to 0 and to 1; a C++ gradient inside the span of
    # the three is exact (docs/parity.md). Every ReLU: the feed-forward blocks', the MLPs'.
    relus = [m_ for m_ in model.modules() if isinstance(getattr(m_, "activation", None), nn.ReLU)]
    ambiguous = [0]

    def with_kink(derivative):
        for m_ in relus:
            m_.activation = KinkReLU(args.kink, derivative, ambiguous)
        try:
            forward_losses()
        finally:
            for m_ in relus:
                m_.activation = nn.ReLU()
        return grads()

    ref_grads = grads()

    def plain_rel(n):
        b = ref_grads[n]
        return float(np.max(np.abs(dump["grad." + n[len("model."):]] - b))) / max(float(np.max(np.abs(b))), 1e-30)

    spans = []
    # Only when some plain error is above the tolerance (two more forward + backward passes);
    # analytically-zero gradients (below) do not count here.
    top_grad = max(float(np.max(np.abs(b))) for b in ref_grads.values())
    needs_span = any(plain_rel(n) > args.tol for n in names
                     if "grad." + n[len("model."):] in dump and float(np.max(np.abs(ref_grads[n]))) > 1e-12 * top_grad)
    if args.kink > 0 and needs_span:
        spans = [with_kink(0.0), with_kink(1.0)]
        print(f"ReLU inputs within {args.kink:g} x max|input| of 0 (either branch is float32 round-off): "
              f"{ambiguous[0] // 2}")
        out, losses = forward_losses()  # restore the plain gradients (and check they are the same)
        for n in names:
            if not np.array_equal(stacked_grad(model, n, layout).detach().numpy(), ref_grads[n]):
                raise SystemExit(f"torch gradients of {n} are not reproducible")

    # Forward values on the valid positions.
    valid = length_mask(trg_lengths, trg_input.shape[1]).numpy()
    B, T = trg_input.shape[0], trg_input.shape[1]
    per_frame = lambda x: np.asarray(x).reshape(B, T, -1)[valid]
    for k in sorted(k for k in dump if k.startswith("forward.")):
        key = k[len("forward."):]
        if key not in FORWARD_NAMES or key not in out:
            report.failures.append(f"{k}: a forward output this model does not have")
            print(f"FAIL forward {key}: this model has no such output (it has {', '.join(x for x in FORWARD_NAMES if x in out)})")
            continue
        if dump[k].size != B * T * (out[key].numel() // (B * T)):
            report.compare("forward", key, dump[k], out[key].detach().numpy())  # the shape failure
            continue
        span = [per_frame(out["frames_alt"].detach().numpy())] if key == "frames" and "frames_alt" in out else []
        report.compare("forward", key, per_frame(dump[k]), per_frame(out[key].detach().numpy()), span=span)
    for key in ("frames",) + (("alpha",) if "alpha" in out else ()):
        if f"forward.{key}" not in dump:
            report.failures.append(f"forward.{key}: not in the dump")
            print(f"FAIL forward {key}: not in the dump")
    if isinstance(head, MdnHead) and head.ambiguous:
        print(f"MDN component choices within {args.kink:g} x max|logit| of a tie (either counts): {head.ambiguous}")

    for key, v in losses.items():
        if f"loss.{key}" not in dump:
            report.failures.append(f"loss.{key}: not in the dump")
            print(f"FAIL loss     {key}: not in the dump")
            continue
        report.compare("loss", key, dump[f"loss.{key}"].reshape(()), v.detach().numpy())
    for k in sorted(k for k in dump if k.startswith("loss.") and k[len("loss."):] not in losses):
        report.failures.append(f"{k}: no loss term of this model (its terms: {', '.join(terms)}, total)")
        print(f"FAIL loss     {k[len('loss.'):]}: no loss term of this model")

    grad_errors = []
    refs = {n: stacked_grad(model, n, layout).detach().numpy() for n in names}
    top = max(float(np.max(np.abs(r))) for r in refs.values())
    for n in names:
        gname = "grad." + n[len("model."):]
        if gname not in dump:
            report.failures.append(f"{gname}: not in the dump")
            print(f"FAIL grad     {n[len('model.'):]}: not in the dump")
            continue
        floor, note = 0.0, ""
        if float(np.max(np.abs(refs[n]))) <= 1e-12 * top and n.endswith(".bias"):
            # Zero in exact arithmetic (the attention key bias: softmax ignores a shift common to
            # a query's scores): float32 leaves round-off, measured against the weight's gradient.
            sibling = n[: -len("bias")] + "weight"
            floor = float(np.max(np.abs(refs[sibling]))) if sibling in refs else top
            note = f" [zero in exact arithmetic; relative to max|{sibling[len('model.'):]} grad| {floor:.3e}]"
        grad_errors.append((report.compare("grad", n[len("model."):], dump[gname], refs[n],
                                           floor, note, [sp[n] for sp in spans]), n))
    extra = sorted(k for k in dump if k.startswith("grad.") and "model." + k[5:] not in names)
    for k in extra:
        report.failures.append(f"{k}: a gradient for no checkpoint tensor")
        print(f"FAIL grad {k}: a gradient for no checkpoint tensor")

    # Greedy decode, free timing, seeded with GT frame 0 (frame t+1 = model(frames 0..t)[t]).
    steps = int(meta["decode"]["steps"])
    ours = dump["decode.frames"]
    if not np.all(dump["decode.lengths"] == steps + 1) or ours.shape[1] != steps + 1:
        report.failures.append("decode: the C++ decode does not have steps + 1 rows for every sentence")
        print("FAIL decode: the C++ decode does not have steps + 1 rows for every sentence")
    report.compare("decode", "seed row = GT frame 0", ours[:, 0], dump["batch.frames"][:, 0])
    # (a) Every step at once: the model on the C++ decoded rows 0..L-1 (causal, so position t
    # sees rows 0..t exactly as step t did) must give rows 1..L. Exact per step: no drift.
    with torch.no_grad():
        rows = torch.from_numpy(ours).to(dtype)
        full = torch.full((rows.shape[0],), rows.shape[1] - 1, dtype=torch.long)
        step_out = model(src, src_lengths, rows[:, :-1], full)
    span = [step_out["frames_alt"].numpy()] if "frames_alt" in step_out else []
    report.compare("decode", f"each step on the C++ prefix, rows 1..{steps}", ours[:, 1:],
                   step_out["frames"].numpy(), span=span)
    # (b) Torch's own free-running decode (its predictions fed back), the end-to-end loop; where
    # the pose head's choice is a float32 tie (MdnHead) it follows the C++ rows.
    if args.ar_steps:
        n = min(args.ar_steps, steps)
        decode = greedy_decode_prefix if args.prefix_decode else greedy_decode
        guide = torch.from_numpy(ours).to(dtype) if args.kink > 0 else None
        decoded = decode(model, src, src_lengths, frames[:, 0], n, guide).numpy()
        report.compare("decode", f"torch's own greedy loop, rows 0..{n}", ours[:, : n + 1], decoded)
        for lo, hi in ((1, 41), (41, 81), (81, n + 1)):  # where along the sequence it drifts
            if lo < hi:
                report.compare("decode", f"  rows {lo}..{hi - 1}", ours[:, lo:hi], decoded[:, lo:hi])

    print("worst gradients:")
    for rel, n in sorted(grad_errors, reverse=True)[:5]:
        print(f"  {rel:.3e}  {n}")
    print("worst relative error per check:")
    for kind, (rel, name) in report.worst.items():
        print(f"  {kind:8s} {rel:.3e}  ({name})")
    if report.failures:
        print(f"PARITY FAILED: {len(report.failures)} check(s) above {args.tol:g}:")
        for f in report.failures[:40]:
            print("  " + f)
        return 1
    print(f"PARITY OK: every check within {args.tol:g}")
    return 0


def cmd_names(args):
    with open(args.config) as f:
        cfg = yaml.safe_load(f)
    model = build_model(cfg, args.src_vocab, args.gloss_vocab)
    for n, shape in sorted(checkpoint_shapes(model).items()):
        print(n, list(shape))
    return 0



# ---------------------------------------------------------------------------------------------
# bench-train: the training step `momp bench train` compares against (experiments/bench/
# bench_train.cpp): this model in float32, the config's stage step by step (joint, or the
# F, F, F, G cycle of bcd), torch.optim.Adam per group, clip_grad_norm_ over the parameters
# that train, on a random batch of the same shape. Prints one JSON line.

def apply_set(cfg, assignment):
    key, _, value = assignment.partition("=")
    node = cfg
    parts = key.split(".")
    for k in parts[:-1]:
        node = node.setdefault(k, {})
    node[parts[-1]] = yaml.safe_load(value)


def cmd_bench_train(args):
    import time
    with open(args.config) as f:
        cfg = yaml.safe_load(f)
    for s in args.set:
        apply_set(cfg, s)
    torch.manual_seed(0)
    model = build_model(cfg, args.src_vocab, args.gloss_vocab).float().train()
    tr = cfg.get("training") or {}
    stage = tr.get("stage") or {"type": "joint"}
    weights = tr.get("loss_weights") or {}
    mixture = isinstance(model.pose_head, MotionPrimitivesHead)
    gating = list(model.pose_head.gating.parameters()) if mixture else []
    gating_ids = {id(p) for p in gating}
    main = [p for p in model.parameters() if id(p) not in gating_ids]
    lrs = tr.get("group_learning_rates") or {}
    groups = [{"params": main, "lr": float(tr.get("learning_rate", 1e-3))}]
    if gating:
        groups.append({"params": gating, "lr": float(lrs.get("gating", tr.get("learning_rate", 1e-3)))})
    betas = tuple(tr.get("adam_betas", (0.9, 0.999)))
    opt = torch.optim.Adam(groups, betas=betas, eps=float(tr.get("adam_eps", 1e-8)))
    clip = float(tr.get("clip_grad_norm", 5.0))

    B, T, S, L = args.batch, args.frames, args.src_tokens, args.gloss_tokens
    g = torch.Generator().manual_seed(11)
    src = torch.randint(4, args.src_vocab, (B, S), generator=g)
    src[:, -1] = 3
    src_lengths = torch.full((B,), S, dtype=torch.long)
    trg_input = torch.rand(B, T, FRAME_SIZE, generator=g) - 0.5
    target = torch.rand(B, T, FRAME_SIZE, generator=g) - 0.5
    trg_input[..., -1] = torch.arange(T) / T
    target[..., -1] = (torch.arange(T) + 1) / T
    trg_lengths = torch.full((B,), T, dtype=torch.long)
    batch = {"trg_lengths": trg_lengths, "gloss": torch.randint(3, max(args.gloss_vocab, 4), (B, L), generator=g),
             "gloss_lengths": torch.full((B,), L, dtype=torch.long), "gloss_blank": 0}
    noise = bool(cfg["model"].get("gaussian_noise", False))
    noise_rate = float(cfg["model"].get("noise_rate", 5.0))
    stds = torch.full((FRAME_SIZE,), 0.01)

    f_per_g = int(stage.get("f_per_g", 3))
    cycle = ["F"] * f_per_g + ["G"] if stage.get("type") in ("bcd", "em") else ["joint"]
    eps = float(stage.get("eps_start", 0.5))
    skipped = {"F": set(stage.get("gating_terms", ["balance", "variance"])),
               "G": set(stage.get("translation_terms", ["ctc"])), "joint": set()}

    def step(phase):
        opt.zero_grad(set_to_none=True)
        train_main, train_gating = phase != "G", phase != "F"
        for p in main:
            p.requires_grad_(train_main)
        for p in gating:
            p.requires_grad_(train_gating)
        x = trg_input
        if noise:  # PT's augmentation as from the second epoch (counter untouched)
            z = torch.randn_like(x) * stds
            z[..., -1] = 0
            x = x + noise_rate * z
        memory = model.encode(src, src_lengths)
        r = model.decode(x, trg_lengths, memory, src_lengths)
        if phase == "F" and stage.get("type") == "bcd":
            head = model.pose_head
            ye = torch.stack([e(r, trg_lengths) for e in head.experts], dim=2)  # [B, T, K, F]
            with torch.no_grad():
                alpha = head.gate(r, trg_lengths)
                w = (1 - eps) * alpha + eps / alpha.shape[-1]
                choice = torch.multinomial(w.reshape(-1, w.shape[-1]), 1).reshape(B, T)
            frames = ye.gather(2, choice[..., None, None].expand(-1, -1, 1, ye.shape[-1])).squeeze(2)
            out = {"frames": frames, "alpha": alpha}
            terms = {"regression": reg_loss_pt(frames, target)}
        else:
            out = {"r": r, **model.pose_head(r, trg_lengths)}
            terms = model.pose_head.losses(out, target, trg_lengths)
        if model.aux_head is not None and train_main:
            out.update(model.aux_head.outputs(r))
            terms.update(model.aux_head.losses(out, batch))
        total = sum(float(weights.get(k, 1.0)) * v for k, v in terms.items() if k not in skipped[phase])
        total.backward()
        active = [p for p in model.parameters() if p.requires_grad]
        if clip > 0:
            torch.nn.utils.clip_grad_norm_(active, clip)
        opt.step()
        return float(total.detach())

    def run_cycle():
        t0 = time.perf_counter()
        for phase in cycle:
            step(phase)
        return (time.perf_counter() - t0) * 1000.0

    first = run_cycle()
    for _ in range(args.warmup):
        run_cycle()
    runs, start = [], time.perf_counter()
    while len(runs) < args.min_runs or time.perf_counter() - start < args.min_time:
        runs.append(run_cycle())
    runs.sort()
    median = runs[len(runs) // 2]
    import json
    print(json.dumps({"peer": "momp_torch.py", "torch": torch.__version__, "threads": torch.get_num_threads(),
                      "blas": blas_name(),
                      "stage": stage.get("type", "joint"), "runs": len(runs), "first_ms": first,
                      "ms_per_step": median / len(cycle), "frames_per_s": 1000.0 * B * T / (median / len(cycle))}))
    return 0

# ---------------------------------------------------------------------------------------------
# bench-decode: momp bench decode's peer. Greedy decoding of exactly --frames steps in gt
# timing (the input counter of step i is the batch's, t / L: no early stop), of a model with
# torch's default initialisation in float32 (decoding work does not depend on the values), on
# a random batch of the bench's shape: greedy_decode (its own per-layer KV caches: the
# self-attention keys and values appended by torch.cat, the cross-attention ones projected once)
# and, with --prefix, greedy_decode_prefix (PT's search.py: the whole prefix re-run per step).
# A run is one whole decode, encoder included, as momp's. Prints one JSON line.

def blas_name():
    show = torch.__config__.show()
    return show.split("BLAS_INFO=")[-1].split(",")[0] if "BLAS_INFO=" in show else "?"


def cmd_bench_decode(args):
    import time
    with open(args.config) as f:
        cfg = yaml.safe_load(f)
    for s in args.set:
        apply_set(cfg, s)
    torch.manual_seed(0)
    model = build_model(cfg, args.src_vocab, args.gloss_vocab).float().eval()

    B, L, S = args.batch, args.frames, args.src_tokens
    g = torch.Generator().manual_seed(7)
    src = torch.randint(4, args.src_vocab, (B, S), generator=g)
    src[:, -1] = 3  # </s>
    src_lengths = torch.full((B,), S, dtype=torch.long)
    first_frame = torch.rand(B, FRAME_SIZE, generator=g) - 0.5
    first_frame[:, -1] = 0.0
    counters = (torch.arange(L, dtype=torch.float32) / L)[None].expand(B, -1)  # gt: t / L
    grad_mode = torch.inference_mode if args.grad_mode == "inference_mode" else torch.no_grad
    modes = {"cached": greedy_decode}
    if args.prefix:
        modes["prefix"] = greedy_decode_prefix

    out = {"peer": "momp_torch.py", "torch": torch.__version__, "threads": torch.get_num_threads(),
           "blas": blas_name(), "grad_mode": args.grad_mode, "torch_compile": "not tried",
           "params": sum(p.numel() for p in model.parameters()), "batch": B, "steps": L, "src_tokens": S,
           "modes": {}}
    for name, decode in modes.items():
        def once():
            t0 = time.perf_counter()
            with grad_mode():
                y = decode(model, src, src_lengths, first_frame, L, counters=counters)
            assert y.shape == (B, L + 1, FRAME_SIZE)
            return (time.perf_counter() - t0) * 1000.0

        first = once()
        for _ in range(args.warmup):
            once()
        runs, start = [], time.perf_counter()
        while len(runs) < args.min_runs or time.perf_counter() - start < args.min_time:
            runs.append(once())
        runs.sort()
        n = len(runs)
        median = runs[n // 2] if n % 2 else 0.5 * (runs[n // 2 - 1] + runs[n // 2])  # as momp's stats_of
        out["modes"][name] = {"runs": len(runs), "first_ms": first, "median_ms": median, "min_ms": runs[0],
                              "ms_per_step": median / L, "frames_per_s": 1000.0 * B * L / median}
    print(json.dumps(out))
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("check", help="compare a C++ dump (tests/test_parity.cpp) with this implementation")
    c.add_argument("--config", required=True, help="the resolved YAML config (the dump's config.yaml)")
    c.add_argument("--dump", required=True, help="the dump directory")
    c.add_argument("--tol", type=float, default=1e-4, help="relative tolerance per tensor (default 1e-4)")
    c.add_argument("--ar-steps", type=int, default=120,
                   help="also run torch's own greedy loop for this many steps (0: skip; default 120)")
    c.add_argument("--prefix-decode", action="store_true",
                   help="torch's loop recomputes the whole prefix per step (PT's way) instead of caching")
    c.add_argument("--kink", type=float, default=1e-5,
                   help="ReLU inputs with |z| <= KINK * max|z| count as either branch (0: off; default 1e-5)")
    c.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    c.add_argument("--dtype", choices=("float64", "float32"), default="float64")
    n = sub.add_parser("names", help="print the checkpoint tensor names a config gives")
    n.add_argument("--config", required=True)
    n.add_argument("--src-vocab", type=int, required=True)
    n.add_argument("--gloss-vocab", type=int, default=0)
    n.add_argument("--threads", type=int, default=1)
    b = sub.add_parser("bench-train", help="time the config's training step (momp bench train's peer)")
    b.add_argument("--config", required=True)
    b.add_argument("--set", action="append", default=[], help="key=value, value parsed as YAML")
    b.add_argument("--src-vocab", type=int, default=2892)
    b.add_argument("--gloss-vocab", type=int, default=1089)
    b.add_argument("--batch", type=int, default=32)
    b.add_argument("--frames", type=int, default=100)
    b.add_argument("--src-tokens", type=int, default=20)
    b.add_argument("--gloss-tokens", type=int, default=10)
    b.add_argument("--warmup", type=int, default=2)
    b.add_argument("--min-runs", type=int, default=5)
    b.add_argument("--min-time", type=float, default=0.5)
    b.add_argument("--threads", type=int, default=1)
    d = sub.add_parser("bench-decode", help="time the config's greedy decoding (momp bench decode's peer)")
    d.add_argument("--config", required=True)
    d.add_argument("--set", action="append", default=[], help="key=value, value parsed as YAML")
    d.add_argument("--src-vocab", type=int, default=2892)
    d.add_argument("--gloss-vocab", type=int, default=1089)
    d.add_argument("--batch", type=int, default=8)
    d.add_argument("--frames", type=int, default=120, help="decoding steps (gt timing: no early stop)")
    d.add_argument("--src-tokens", type=int, default=20)
    d.add_argument("--prefix", action="store_true", help="also time the full-prefix recomputation")
    d.add_argument("--grad-mode", choices=("inference_mode", "no_grad"), default="inference_mode")
    d.add_argument("--warmup", type=int, default=2)
    d.add_argument("--min-runs", type=int, default=5)
    d.add_argument("--min-time", type=float, default=0.5)
    d.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    # One thread by default: the check's many small ops run 20x slower with two spinning
    # OpenMP threads on a loaded 2-core machine (measured), and the big ones barely gain.
    torch.set_num_threads(args.threads)
    return {"check": cmd_check, "names": cmd_names, "bench-train": cmd_bench_train,
            "bench-decode": cmd_bench_decode}[args.cmd](args)


if __name__ == "__main__":
    sys.exit(main())
