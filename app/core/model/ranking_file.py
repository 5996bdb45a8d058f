"""The ``ranking`` object of a model file: its provenance keys checked (order kind, stability, kept).

:class:`~app.core.model.primitive.Primitive` checks ``ranking.order`` and
``ranking.entry_lambda1`` itself and hands the rest to :func:`validate_provenance`
when it reads a model file; the rooms that write these keys are
:mod:`app.core.rank` (the order, top-k) and :mod:`app.core.evaluate.stability`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["validate_provenance", "ProvenanceError", "ORDER_KINDS", "STABILITY_SCHEMES"]


#: What ``ranking.order`` of a model file is: the paper's entry order, the
#: contribution order (backward elimination, :mod:`app.core.rank.topk`) or an
#: order given otherwise (e.g. the rank order of a kept subset).
ORDER_KINDS = ("entry", "contribution", "given")
#: Resampling schemes of ``ranking.stability`` (:mod:`app.core.evaluate.stability`).
STABILITY_SCHEMES = ("residual-blocks", "demonstrations")
_STABILITY_MODES = ("refit", "fixed")


class ProvenanceError(ValueError):
    """A ranking provenance field is malformed; the message names the field."""


def _field(name: str, msg: str) -> ProvenanceError:
    return ProvenanceError(f"field 'ranking.{name}': {msg}")


def _int(v: object, name: str, lo: int, hi: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
        raise _field(name, f"expected a whole number, got {v!r}")
    if v < lo or (hi is not None and v > hi):
        raise _field(name, f"is {v}, expected {lo} … {hi}" if hi is not None else f"is {v}, expected >= {lo}")
    return int(v)


def _share(v: object, name: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) \
            or not 0.0 <= float(v) <= 1.0:
        raise _field(name, f"expected a share in [0, 1], got {v!r}")
    return float(v)


def _permutation(v: object, name: str, k: int) -> list[int]:
    if not isinstance(v, (list, tuple)) or sorted(_int(x, f"{name}[{i}]", 0, k - 1)
                                                  for i, x in enumerate(v)) != list(range(k)):
        raise _field(name, f"expected a permutation of the {k} feature indices 0 … {k - 1}")
    return [int(x) for x in v]


def validate_provenance(ranking: dict, k: int) -> dict:
    """Check the provenance keys of a model file's ``ranking`` object; return it normalised.

    Keys (all optional; old files have none):

    - ``order_kind``: one of :data:`ORDER_KINDS` (what ``order`` is; "entry" if absent);
    - ``entry_order``, ``contribution_order``: permutations of the k features;
    - ``stability``: ``scheme`` (:data:`STABILITY_SCHEMES`), ``mode``
      ("refit" | "fixed"), ``order_kind`` ("entry" | "contribution"),
      ``n_resamples`` ≥ 1, ``top_k`` in 1 … k, ``block_length`` (int ≥ 1 or
      null), ``seed`` (int or null), ``reference`` (a permutation),
      ``top_k_frequency`` (k shares), ``set_agreement`` (k shares),
      ``order_agreement`` (a share), ``stable_k`` in 0 … k, ``verdict`` (text),
      ``cancelled`` (bool), ``seconds`` / ``cpu_seconds`` (≥ 0);
    - ``kept``: ``from_n_features`` ≥ k, ``features`` (k distinct indices
      below it), ``order_kind``, ``target`` ("demonstrations" | "primitive").

    Raises
    ------
    ProvenanceError
        (a ``ValueError``) naming the field.
    """
    out = dict(ranking)
    kind = out.get("order_kind", "entry")
    if kind not in ORDER_KINDS:
        raise _field("order_kind", f"is {kind!r}, expected one of {ORDER_KINDS}")
    for key in ("entry_order", "contribution_order"):
        if key in out and out[key] is not None:
            out[key] = _permutation(out[key], key, k)
    st = out.get("stability")
    if st is not None:
        if not isinstance(st, dict):
            raise _field("stability", "expected an object or null")
        for key in ("scheme", "mode", "n_resamples", "top_k", "top_k_frequency", "set_agreement",
                    "order_agreement", "stable_k", "verdict"):
            if key not in st:
                raise _field(f"stability.{key}", "missing")
        if st["scheme"] not in STABILITY_SCHEMES:
            raise _field("stability.scheme", f"is {st['scheme']!r}, expected one of {STABILITY_SCHEMES}")
        if st["mode"] not in _STABILITY_MODES:
            raise _field("stability.mode", f"is {st['mode']!r}, expected one of {_STABILITY_MODES}")
        if st.get("order_kind", "entry") not in ("entry", "contribution"):
            raise _field("stability.order_kind", f"is {st.get('order_kind')!r}, expected 'entry' or 'contribution'")
        _int(st["n_resamples"], "stability.n_resamples", 1)
        _int(st["top_k"], "stability.top_k", 1, max(k, 1))
        _int(st["stable_k"], "stability.stable_k", 0, k)
        for key in ("top_k_frequency", "set_agreement"):
            v = st[key]
            if not isinstance(v, (list, tuple)) or len(v) != k:
                raise _field(f"stability.{key}", f"expected {k} shares (one per feature)")
            for i, x in enumerate(v):
                _share(x, f"stability.{key}[{i}]")
        _share(st["order_agreement"], "stability.order_agreement")
        if not isinstance(st["verdict"], str):
            raise _field("stability.verdict", "expected text")
        if st.get("block_length") is not None:
            _int(st["block_length"], "stability.block_length", 1)
        if st.get("seed") is not None:
            _int(st["seed"], "stability.seed", 0)
        if st.get("reference") is not None:
            _permutation(st["reference"], "stability.reference", k)
        for key in ("seconds", "cpu_seconds"):
            v = st.get(key)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or v < 0):
                raise _field(f"stability.{key}", f"expected a number of seconds >= 0, got {v!r}")
        if "cancelled" in st and not isinstance(st["cancelled"], bool):
            raise _field("stability.cancelled", f"expected true or false, got {st['cancelled']!r}")
    kept = out.get("kept")
    if kept is not None:
        if not isinstance(kept, dict):
            raise _field("kept", "expected an object or null")
        for key in ("from_n_features", "features"):
            if key not in kept:
                raise _field(f"kept.{key}", "missing")
        total = _int(kept["from_n_features"], "kept.from_n_features", k)
        feats = kept["features"]
        if not isinstance(feats, (list, tuple)) or len(feats) != k:
            raise _field("kept.features", f"expected {k} feature indices of the original primitive")
        idx = [_int(x, f"kept.features[{i}]", 0, total - 1) for i, x in enumerate(feats)]
        if len(set(idx)) != len(idx):
            raise _field("kept.features", "repeated index")
        if kept.get("order_kind", "given") not in ORDER_KINDS:
            raise _field("kept.order_kind", f"is {kept.get('order_kind')!r}, expected one of {ORDER_KINDS}")
        if kept.get("target", "demonstrations") not in ("demonstrations", "primitive"):
            raise _field("kept.target", f"is {kept.get('target')!r}, expected 'demonstrations' or 'primitive'")
    return out
