"""The batch's item: retarget -> track (the modes asked) -> plausibility report, one motion.

It runs the code path of `emosim evaluate`: `retarget.pipeline.reference_from_file` for a
file (a reference .npz as it is, any clip retargeted), `emosim.evaluate.evaluate_reference`
for the report; a generated motion is generated from its PB first (`emosim.model.generate`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from emosim.batch.items import BatchItem
from emosim.errors import ConfigError

__all__ = ["PipelineConfig", "evaluate_item", "flatten", "emotion_summary", "write_emotion_summary"]

RETARGET_CHOICES: tuple[str, ...] = ("default", "fast")


@dataclasses.dataclass(frozen=True)
class PipelineConfig:
    """What each item computes (part of every item's key).

    Attributes:
        modes: physics modes of the report (`emosim.evaluate.ReportConfig.modes`, default all three).
        feasibility: the per-frame contact QP (required residual).
        self_collision: the self-collision probe.
        retarget: "default" (`RetargetConfig()`, as `emosim evaluate`) or "fast" (preview quality).
        search: the balance mode runs with the correction search (`emosim.sim.search`, defaults).
        balance: settings of the balance controller that differ from `BalanceConfig`'s defaults,
            as (field, value) pairs (`emosim batch --balance KEY=VALUE`); a dict is accepted.
    """

    modes: tuple[str, ...] = ("balance", "pd", "assist")
    feasibility: bool = True
    self_collision: bool = True
    retarget: str = "default"
    search: bool = False
    balance: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "modes", tuple(self.modes))
        pairs = self.balance.items() if isinstance(self.balance, dict) else self.balance
        object.__setattr__(self, "balance", tuple(sorted((str(k), v) for k, v in pairs)))
        if self.balance and "balance" not in self.modes:
            raise ConfigError(f"balance settings {dict(self.balance)}: they set the balance controller; modes are {self.modes}")
        if self.retarget not in RETARGET_CHOICES:
            raise ConfigError(f"retarget {self.retarget!r}: expected one of {', '.join(RETARGET_CHOICES)}")
        if self.search and "balance" not in self.modes:
            raise ConfigError(f"search: corrections are searched over the balance controller; modes are {self.modes}")
        self.report_config()  # checks the modes

    def report_config(self):
        """The `emosim.evaluate.ReportConfig` of these settings."""
        from emosim.evaluate import ReportConfig
        from emosim.sim import TrackConfig
        from emosim.sim.search import SearchConfig

        from emosim.sim.balance import BalanceConfig

        try:
            balance = BalanceConfig(**dict(self.balance))
        except (TypeError, ConfigError) as err:  # an unknown field (a hand-edited payload) or a value out of range
            raise ConfigError(f"balance settings {dict(self.balance)}: {err}") from None
        track = TrackConfig(mode="balance", search=SearchConfig() if self.search else None, balance=balance)
        return ReportConfig(modes=self.modes, self_collision=self.self_collision, feasibility=self.feasibility, track=track)

    def retarget_config(self):
        """The `retarget.RetargetConfig` of these settings."""
        from retarget import RetargetConfig

        return RetargetConfig.fast() if self.retarget == "fast" else RetargetConfig()

    def to_dict(self) -> dict:
        """JSON-able form (the `config` of every payload; `search` only when on and `balance` only
        when set, so the keys of items made before they existed stay the same)."""
        out = {**dataclasses.asdict(self), "modes": list(self.modes), "balance": dict(self.balance)}
        if not self.search:
            del out["search"]
        if not self.balance:
            del out["balance"]
        return out

    @classmethod
    def from_dict(cls, d: dict) -> "PipelineConfig":
        """Inverse of `to_dict`."""
        return cls(**{**d, "modes": tuple(d["modes"])})


def flatten(report: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dicts as one level of dotted keys ({"balance": {"completed": 1}} -> {"balance.completed": 1})."""
    flat: dict[str, Any] = {}
    for key, value in report.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


def evaluate_item(item: BatchItem, shared: Any) -> dict[str, Any]:
    """The flattened plausibility report of one item, with its emotion and behaviour labels.

    Args:
        item: payload kind "clip" (a file) or "generate" (see `emosim.batch.items`).
        shared: {"models": {path: TrainedRNNPB}} for generated items.
    """
    from retarget.pipeline import reference_from_file as load_reference
    from emosim.evaluate import evaluate_reference

    payload = item.payload
    config = PipelineConfig.from_dict(payload["config"])
    if payload["kind"] == "clip":
        reference, clip = load_reference(Path(payload["path"]), config.retarget_config())
    elif payload["kind"] == "generate":
        import numpy as np

        from emosim.model.generate import generate
        from retarget import retarget

        clip = generate(shared["models"][payload["model"]], np.asarray(payload["pb"]), payload["seconds"],
                        out_fps=payload["fps"], emotion=payload["emotion"])
        reference = retarget(clip, config=config.retarget_config())
    else:
        raise ConfigError(f"item {item.name}: unknown kind {payload['kind']!r}; expected clip or generate")
    report = evaluate_reference(reference, config.report_config(), name=item.name)
    report.pop("name", None)
    labels = {"emotion": clip.emotion if clip is not None else None,
              "behaviour": clip.behaviour if clip is not None else None}
    if payload["kind"] == "generate":
        labels["emotion"] = payload["target"]  # trained PBs are emotions, midpoints "joy+sadness"
    return {**labels, **flatten(report)}


def emotion_summary(rows: list[dict[str, Any]], modes: tuple[str, ...]) -> dict[str, dict[str, float]]:
    """Per emotion (the `emotion` column; "-" when unlabelled), over its ok rows: the fraction of
    rollouts completed and the mean foot skate per mode, and the reference's mean required residual.

    Returns:
        {emotion: {"balance completed": 0.8, "balance skate (cm/s)": 1.2, ...,
        "reference residual (bw)": 0.05}} (NaN where no row has the measure).
    """
    import numpy as np

    measures = [(f"{m} completed", f"{m}.completed") for m in modes]
    measures += [(f"{m} skate (cm/s)", f"{m}.foot_skate_cm_s_mean") for m in modes]
    measures += [("reference skate (cm/s)", "reference.foot_skate_cm_s_mean"),
                 ("reference residual (bw)", "reference.required_residual_bw_mean")]
    ok = [r for r in rows if r.get("status") == "ok"]
    out: dict[str, dict[str, float]] = {}
    for emotion in sorted({str(r.get("emotion") or "-") for r in ok}):
        group = [r for r in ok if str(r.get("emotion") or "-") == emotion]
        out[emotion] = {"items": float(len(group))}
        for label, column in measures:
            values = [float(r[column]) for r in group if r.get(column) is not None]
            out[emotion][label] = float(np.mean(values)) if values else float("nan")
    return out


def write_emotion_summary(rows: list[dict[str, Any]], modes: tuple[str, ...], folder: str | Path) -> list[Path]:
    """by_emotion.{parquet,csv,md} (`emotion_summary`) and by_emotion.png (one bar panel per measure)."""
    from emosim.batch.table import write_table
    from emosim.plots import plot_feature_bars

    summary = emotion_summary(rows, modes)
    if not summary:
        return []
    folder = Path(folder)
    written = write_table([{"emotion": e, **v} for e, v in summary.items()], folder, stem="by_emotion")
    plottable = {e: {k: v for k, v in s.items() if k != "items"} for e, s in summary.items()}
    plot_feature_bars(plottable, folder / "by_emotion.png", title="per emotion: completed, foot skate, residual")
    return written + [folder / "by_emotion.png"]
