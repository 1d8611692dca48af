"""Re-ID retrieval metrics: CMC rank-k and mean average precision (mAP).

Queries are searched in a gallery by cosine distance between unit features. A query whose
identity is absent from the gallery is skipped (it has no correct answer to rank).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def cmc_map(
    query_features: np.ndarray,
    query_ids: Sequence[str] | np.ndarray,
    gallery_features: np.ndarray,
    gallery_ids: Sequence[str] | np.ndarray,
    ranks: Sequence[int] = (1, 5),
) -> dict[str, float]:
    """(Q, D) and (G, D) unit features with their identities -> ``rank1``, ``rank5``, ...,
    ``mAP`` and ``queries`` (how many queries were scored)."""
    q_ids = np.asarray(query_ids)
    g_ids = np.asarray(gallery_ids)
    if len(query_features) != len(q_ids) or len(gallery_features) != len(g_ids):
        raise ValueError("cmc_map: features and identities differ in length")
    distance = 1.0 - np.asarray(query_features) @ np.asarray(gallery_features).T  # (Q, G)
    order = np.argsort(distance, axis=1, kind="stable")
    hits = g_ids[order] == q_ids[:, None]  # (Q, G), gallery sorted nearest first
    valid = hits.any(axis=1)
    hits = hits[valid]
    out = {"queries": float(len(hits))}
    if len(hits) == 0:
        out.update({f"rank{k}": float("nan") for k in ranks} | {"mAP": float("nan")})
        return out
    first = np.argmax(hits, axis=1)  # 0-based rank of the first correct match
    for k in ranks:
        out[f"rank{k}"] = float(np.mean(first < k))
    cum = np.cumsum(hits, axis=1)
    precision = cum / np.arange(1, hits.shape[1] + 1)
    ap = (precision * hits).sum(axis=1) / hits.sum(axis=1)
    out["mAP"] = float(np.mean(ap))
    return out
