"""`pushpy train`: the mode-schedule classifier (model §7) from a labelled dataset.

Cross-entropy over the 8 segment heads, input normalisation from the training set, Adam,
early stopping on the validation loss, seeded. With symmetry on, inputs in the dataset are
already mirrored on counter-clockwise lobes and the targets are mirrored with them (labels
1 and 2 swap), so the network learns one lobe's map.

Reports on the validation set: accuracy per segment (bar chart), whole-schedule accuracy,
the majority-class baseline, and the cost regret of the predicted schedule (its QP optimum
plus mode cost from the Rust MPC with the labels' own settings) against the label's
objective.

The manifest's label settings (``trainer.settings``) go into the model's metadata, where a
learned controller checks them against its own. A manifest without them (format 1, made
before they were recorded) is refused unless ``assume_settings`` names the preset that is
known to have labelled it; the report says which it was.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from trainer import dataset as ds


@dataclass(frozen=True)
class TrainConfig:
    architecture: str = "shared"
    epochs: int = 300
    batch_size: int = 512
    lr: float = 2e-3
    weight_decay: float = 0.0
    patience: int = 20
    seed: int = 0
    regret_samples: int = 2000
    threads: int = 0  # 0: torch's default


def _labels(strings: np.ndarray) -> np.ndarray:
    return np.array([[int(c) for c in s] for s in strings], dtype=np.int64)


def mirror_labels(labels: np.ndarray) -> np.ndarray:
    """Swaps slide left (1) and slide right (2)."""
    out = labels.copy()
    out[labels == 1] = 2
    out[labels == 2] = 1
    return out


def prepare(split: dict[str, np.ndarray], symmetry: bool, turn_of: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """Network inputs and targets (targets mirrored where the inputs are). Without the
    symmetry, ``turn_of(t)`` (the track's turn direction, ``pushcore::classifier::turn``) is
    the fifth input: nothing else tells the network which way the track turns."""
    cols = [split[f"f{k}"] for k in range(4)]
    if not symmetry and turn_of is not None:
        cols.append(turn_of(split["t"]))
    x = np.stack(cols, axis=1).astype(np.float32)
    y = _labels(split["label"])
    if symmetry:
        m = split["mirrored"].astype(bool)
        y[m] = mirror_labels(y[m])
    return x, y


def turn_of(dcfg: dict[str, Any]) -> Any:
    """The turn direction along a dataset's track: the sign of its nominal turn rate."""
    import pushpy

    track = pushpy.Track.eight(radius=float(dcfg["radius"]), speed=float(dcfg["speed"]))
    return lambda t: np.sign(np.asarray(track.twist(np.asarray(t, dtype=float)))[:, 2])


def _stem(dcfg: dict[str, Any], labelled_with: dict[str, Any] | None) -> str:
    """The model file's stem of a dataset (``pushpy.shipped.model_stem``)."""
    import pushpy
    from pushpy.shipped import model_stem
    from pushpy.sliders import slider_name

    if labelled_with is not None and "slider" in labelled_with:
        return model_stem(dcfg["pusher"], slider_name(pushpy.Slider(**labelled_with["slider"])))
    return model_stem(dcfg["pusher"], dcfg.get("slider", "square"))


def train(
    data_dir: str | os.PathLike[str], out: str | os.PathLike[str], cfg: TrainConfig, *, assume_settings: str | None = None
) -> dict[str, Any]:
    """Trains and writes `<out>/<pusher>.safetensors`, `<pusher>.report.json` and `<pusher>.accuracy.png`.

    `python/pushpy/models/` holds the shipped files in exactly this layout (`pushpy train --out python/pushpy/models`).
    `assume_settings` (``"paper"`` / ``"default"``) is used only for a manifest that records
    no label settings.
    """
    import torch
    from torch import nn

    from trainer.export import export
    from trainer.model import ModeNet

    data_dir, out = Path(data_dir), Path(out)
    manifest = json.loads((data_dir / "manifest.json").read_text())
    if not manifest.get("complete"):
        raise ValueError(f"dataset {data_dir} is incomplete: run `pushpy dataset` on it again to resume")
    dcfg = manifest["config"]
    labelled_with, source = manifest_settings(manifest, data_dir, assume_settings)
    symmetry = bool(dcfg["symmetry"])
    train_raw, val_raw = ds.load(data_dir, "train"), ds.load(data_dir, "val")
    turn = None if symmetry else turn_of(dcfg)
    xtr, ytr = prepare(train_raw, symmetry, turn)
    xva, yva = prepare(val_raw, symmetry, turn)

    torch.manual_seed(cfg.seed)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    net = ModeNet(cfg.architecture, n_input=xtr.shape[1])
    net.set_normalisation(xtr.mean(axis=0), xtr.std(axis=0) + 1e-12)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=0.5, patience=max(1, cfg.patience // 3))
    loss_fn = nn.CrossEntropyLoss()
    xt, yt = torch.from_numpy(xtr), torch.from_numpy(ytr)
    xv, yv = torch.from_numpy(xva), torch.from_numpy(yva)
    gen = torch.Generator().manual_seed(cfg.seed)

    def val_loss() -> float:
        with torch.no_grad():
            return float(loss_fn(net(xv).reshape(-1, 3), yv.reshape(-1)))

    best, best_state, bad, history = float("inf"), None, 0, []
    start = time.perf_counter()
    for epoch in range(cfg.epochs):
        net.train()
        perm = torch.randperm(len(xt), generator=gen)
        total = 0.0
        for i in range(0, len(xt), cfg.batch_size):
            idx = perm[i : i + cfg.batch_size]
            opt.zero_grad()
            loss = loss_fn(net(xt[idx]).reshape(-1, 3), yt[idx].reshape(-1))
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        net.eval()
        vl = val_loss()
        sched.step(vl)
        history.append({"epoch": epoch, "train_loss": total / len(xt), "val_loss": vl})
        if vl < best - 1e-5:
            best, bad = vl, 0
            best_state = {k: v.clone() for k, v in net.state_dict().items()}
        else:
            bad += 1
            if bad >= cfg.patience:
                break
    if best_state is not None:
        net.load_state_dict(best_state)
    net.eval()
    with torch.no_grad():
        pred = net(xv).argmax(dim=-1).numpy()
    report = evaluate(pred, yva, ytr, val_raw, dcfg, labelled_with, cfg)
    report.update(
        {
            "train_config": asdict(cfg),
            "dataset": {"dir": str(data_dir), "digest": manifest["digest"], "config": dcfg, "settings_source": source},
            "labelled_with": labelled_with,
            "epochs_run": len(history),
            "best_val_loss": best,
            "train_seconds": time.perf_counter() - start,
            "history": history[-5:],
        }
    )
    out.mkdir(parents=True, exist_ok=True)
    # The file stem: point, line, point-disk, point-tee-face0 (pushpy.shipped.model_stem), by
    # the slider the labels were made with.
    pusher = _stem(dcfg, labelled_with)
    model_path = out / f"{pusher}.safetensors"
    summary = {k: report[k] for k in ("segment_accuracy", "schedule_accuracy", "regret")}
    export(net, model_path, pusher=dcfg["pusher"], symmetry=symmetry, dataset_digest=manifest["digest"],
           labelled_with=labelled_with, report=summary)  # fmt: skip
    tmp = out / f"{pusher}.report.json.tmp"
    tmp.write_text(json.dumps(report, indent=2) + "\n")
    os.replace(tmp, out / f"{pusher}.report.json")
    from pushpy import plots

    plots.bars(out / f"{pusher}.accuracy.png", [str(k + 1) for k in range(8)], report["segment_accuracy"],
               title=f"{pusher} pusher: validation accuracy per segment", ylabel="accuracy")  # fmt: skip
    # The files' stem for the caller (not part of the written report).
    return {**report, "model_path": str(model_path)}


def manifest_settings(manifest: dict[str, Any], data_dir: Path, assume: str | None = None) -> tuple[dict[str, Any], str]:
    """The label settings of a dataset and where they come from (``"manifest"`` or
    ``"assumed: <preset>"``)."""
    from trainer import settings as label_settings

    pusher = manifest["config"]["pusher"]
    recorded = manifest.get("settings")
    if recorded is not None:
        return label_settings.validate(recorded, pusher), "manifest"
    if assume is None:
        raise ValueError(
            f"dataset {data_dir} records no label settings (manifest format {manifest.get('format_version')}, made "
            "before they were recorded): relabel it, or pass --assume-settings paper|default if you know which "
            "settings labelled it"
        )
    return label_settings.preset(pusher, assume, manifest["config"].get("slider", "square")), f"assumed: {assume}"


def evaluate(
    pred: np.ndarray,
    target: np.ndarray,
    train_target: np.ndarray,
    val_raw: dict[str, np.ndarray],
    dcfg: dict[str, Any],
    labelled_with: dict[str, Any],
    cfg: TrainConfig,
) -> dict[str, Any]:
    """Accuracies, majority baseline and cost regret of predictions `pred` [n, 8]."""
    seg_acc = (pred == target).mean(axis=0)
    majority = np.array([np.bincount(train_target[:, k], minlength=3).argmax() for k in range(8)])
    base_acc = (target == majority).mean(axis=0)
    regret = cost_regret(pred, val_raw, dcfg, labelled_with, cfg.regret_samples, cfg.seed)
    return {
        "segment_accuracy": [float(a) for a in seg_acc],
        "majority_baseline_accuracy": [float(a) for a in base_acc],
        "schedule_accuracy": float((pred == target).all(axis=1).mean()),
        "n_val": len(target),
        "regret": regret,
    }


def cost_regret(
    pred: np.ndarray, val_raw: dict[str, np.ndarray], dcfg: dict[str, Any], labelled_with: dict[str, Any], n: int,
    seed: int,
) -> dict[str, float]:  # fmt: skip
    """Relative cost regret ``(J(pred) - J(label)) / |J(label)|`` on up to `n` samples, with
    the MPC, slider and pusher the labels were made with."""
    import pushpy
    from trainer import settings as label_settings

    track = pushpy.Track.eight(radius=dcfg["radius"], speed=dcfg["speed"])
    pusher = label_settings.make_pusher(dcfg["pusher"], labelled_with["slider"], labelled_with["pusher"],
                                        base_slider=dcfg.get("slider", "square"))  # fmt: skip
    mpc = pushpy.Mpc(pusher, track, **label_settings.mpc_kwargs(labelled_with["mpc"]))
    rng = np.random.default_rng(seed)
    idx = rng.choice(len(pred), size=min(n, len(pred)), replace=False)
    xs_star, _ = track.nominal(val_raw["t"][idx], pusher)
    ew = np.stack([val_raw[k][idx] for k in ("ex_world", "ey_world", "etheta", "ep")], axis=1)
    xs = xs_star + ew
    regrets, infeasible = [], 0
    for j, i in enumerate(idx):
        sched = pred[i]
        if dcfg["symmetry"] and val_raw["mirrored"][i]:
            sched = mirror_labels(sched)
        res = mpc.solve_qp(float(val_raw["t"][i]), xs[j], "".join(str(int(m)) for m in sched))
        if not np.isfinite(res["objective"]):
            infeasible += 1
            continue
        ref = float(val_raw["objective"][i])
        regrets.append((res["objective"] - ref) / max(abs(ref), 1e-12))
    r = np.asarray(regrets) if regrets else np.array([np.nan])
    return {
        "median": float(np.median(r)),
        "p95": float(np.percentile(r, 95)),
        "mean": float(np.mean(r)),
        "infeasible": int(infeasible),
        "samples": len(idx),
    }
