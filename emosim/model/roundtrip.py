"""The round trip, the paper's common coding: a generated clip, recognised, gives back the PB it came from.

Generation and recognition share one network, so a clip generated from a PB
and then recognised (batch recognition, weights frozen, on the clip's own
frames) should return that PB. `round_trip_report` generates every trained PB
and every midpoint of two, recognises the clips together and reports:

* trained PBs: whether the recognised emotion is the PB's own, and the
  distance between the recognised and the generating PB;
* midpoints: the distance between the recognised PB and the midpoint, against
  the distance between the two parents, and whether the recognised PB lies
  nearer the midpoint than either parent.
"""

from __future__ import annotations

import numpy as np

from emosim.model.generate import generate, pb_targets
from emosim.model.recognize import recognize
from emosim.model.trained import TrainedRNNPB

__all__ = ["round_trip_report"]


def round_trip_report(model: TrainedRNNPB, seconds: float = 5.0, warmup_s: float = 1.0, foot_lock: bool = True) -> dict:
    """Generate each trained PB and midpoint for `warmup_s` + `seconds`, recognise the last `seconds`.

    The first `warmup_s` is the transient from the borrowed start pose (as in
    `case_studies.midpoint_report`), not the motion the PB encodes. Clips are
    generated at the model's rate through the same path as any generation
    (`foot_lock`: the feet locked to the network's contact channels).

    Returns:
        {"trained": {emotion: {recognised, correct, pb, pb_recognised, pb_distance}},
         "midpoints": {"a+b": {pb, pb_recognised, distance_to_midpoint, parents_distance,
                               distance_to_parents, nearer_midpoint}},
         "trained_correct_frac", "trained_pb_distance_mean", "midpoints_nearer", "midpoints_total"}
    """
    names, cents = model.centroids()
    centroid = dict(zip(names, cents))
    targets = pb_targets(model, "trained") + pb_targets(model, "midpoints")
    clips = []
    for name, pb in targets:
        clip = generate(model, pb, seconds + warmup_s, emotion=name if name in centroid else None, foot_lock=foot_lock)
        clips.append(clip.frames(int(round(warmup_s * clip.fps))))
    rec = recognize(model, clips)
    trained, mids = {}, {}
    for (name, pb), got, label in zip(targets, rec.pb, rec.labels):
        if name in centroid:
            trained[name] = {"recognised": label, "correct": label == name, "pb": pb.tolist(),
                             "pb_recognised": got.tolist(), "pb_distance": float(np.linalg.norm(got - pb))}
            continue
        a, b = name.split("+")
        to_parents = {p: float(np.linalg.norm(got - centroid[p])) for p in (a, b)}
        d_mid = float(np.linalg.norm(got - pb))
        mids[name] = {"pb": pb.tolist(), "pb_recognised": got.tolist(), "recognised": label,
                      "distance_to_midpoint": d_mid, "parents_distance": float(np.linalg.norm(centroid[a] - centroid[b])),
                      "distance_to_parents": to_parents, "nearer_midpoint": bool(d_mid < min(to_parents.values()))}
    return {"seconds": seconds, "warmup_s": warmup_s, "foot_lock": foot_lock, "trained": trained, "midpoints": mids,
            "trained_correct_frac": float(np.mean([t["correct"] for t in trained.values()])),
            "trained_pb_distance_mean": float(np.mean([t["pb_distance"] for t in trained.values()])),
            "midpoints_nearer": int(sum(m["nearer_midpoint"] for m in mids.values())), "midpoints_total": len(mids)}
