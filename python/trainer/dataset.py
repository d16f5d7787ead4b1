"""`pushpy dataset`: labelled mode schedules from the exact hybrid MPC (model §7).

Samples: ``t ~ U[0, T)`` along the 8-track, body-frame error
``e ~ N(0, diag(0.03, 0.03, 0.4, 0.025)^2)`` (redrawn while the pusher would leave the face),
world state ``x = x*(t) ⊕ e``; the label is the exact search's schedule. On a face that is not
its own mirror image each sample's error is scaled by its own factor, log-uniform in
``ASYMMETRIC_ERROR_SCALE`` (``DatasetConfig.error_scale``), so that the labels also cover the
sub-millimetre, sub-degree errors the closed loop tracks at (model §7).

The labeller is ``HybridMpc`` with the project's default MPC settings, the named slider
(``square`` or ``disk``) and the paper's pusher, each overridable (``DatasetConfig.mpc``,
``slider_params``, ``pusher_params``; the ``--mpc``, ``--slider-params``, ``--pusher-params``
flags of ``pushpy dataset``).

Layout of an output directory::

    manifest.json              config, the full label settings, counts, per-shard digests,
                               dataset digest
    train-00000.parquet ...    one shard per `shard_size` samples, written atomically
    val-00000.parquet ...

Every shard is a pure function of ``(config, hint, split, shard index)``, so the process pool
and Ray give byte-identical labels, and a killed run resumes by skipping the shards that exist
and verify (a shard is written to a temporary name and renamed, so none is ever half
written). The manifest's ``settings`` are the full effective label settings
(``trainer.settings``: ``{"mpc": .., "slider": .., "pusher": ..}``, read back through the
bindings, which parse the overrides exactly as for the labeller); resuming with a config
or settings that differ in any key is refused, naming each differing key.

The hint is a classifier whose prediction each search solves first as its incumbent (by
default the shipped model of the pusher and slider, when there is one for the labeller's
segments; ``--hint none`` labels without). A better incumbent lets more QPs stop at their
cutoff: it changes the work (the ``nodes`` column), never a label or an objective
(``tests/test_dataset.py``). The manifest records it (file name and SHA-256), and a resume
with another hint is refused like one with other settings.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from trainer import settings as label_settings

ERROR_STD = (0.03, 0.03, 0.4, 0.025)
# The disk's contact angle error (model §11): the square's 0.025 m as arc length.
DISK_ERROR_STD = (0.03, 0.03, 0.4, 0.55)
#: The error's scale factors of a face that is not its own mirror image (``error_scale``):
#: log-uniform from 0.003 to 1 of ``error_std``. The closed loop tracks such a face at errors
#: of 0.3 % to 5 % of the standard deviations (0.1 to 2 mm, 0.2 degrees), where the exact
#: search sticks only within about half a degree of heading error; a Gaussian of the full
#: width puts almost no labels there, and a network trained on it slid on the nominal itself.
ASYMMETRIC_ERROR_SCALE = (0.003, 1.0)
NO_ERROR_SCALE = (1.0, 1.0)
#: 2: the manifest records the label settings (``settings``) and the config the overrides.
FORMAT_VERSION = 2
COLUMNS = (
    "t",
    "ex_world", "ey_world", "etheta", "ep",
    "f0", "f1", "f2", "f3",
    "mirrored", "label", "objective", "nodes", "status",
)  # fmt: skip


@dataclass(frozen=True)
class DatasetConfig:
    """What a dataset is a function of."""

    pusher: str = "point"
    slider: str = "square"
    n_train: int = 117_630
    n_val: int = 58_815
    seed: int = 0
    shard_size: int = 2_000
    #: Mirror the inputs of counter-clockwise turns (model §7). ``None``: where the mirror
    #: holds (``pushpy.sliders.mirror_symmetric``: the square, the disk, the tee on face 0).
    symmetry: bool | None = None
    radius: float = 0.15
    speed: float = 0.05
    error_std: tuple[float, float, float, float] | None = None
    #: Each sample's error is ``error_std`` times a factor log-uniform in ``[lo, hi]`` (drawn
    #: after the times, before the error). ``None``: the slider's, ``ASYMMETRIC_ERROR_SCALE``
    #: on a face that is not its own mirror image, else ``(1, 1)`` (no factor drawn: the
    #: samples of the square, the disk and the tee's face 0 are as they always were).
    error_scale: tuple[float, float] | None = None
    #: Overrides of the labeller's MPC settings (``MpcSettings`` keys; ``{"paper": true}``
    #: starts from the paper's), of the named slider's parameters (``SliderParams`` keys)
    #: and of the pusher's (``PusherParams``).
    mpc: dict[str, Any] | None = None
    slider_params: dict[str, Any] | None = None
    pusher_params: dict[str, Any] | None = None
    format_version: int = FORMAT_VERSION

    def __post_init__(self) -> None:
        from pushpy.sliders import SLIDERS

        if self.slider not in SLIDERS:
            raise ValueError(f"unknown slider {self.slider!r}: use one of {', '.join(SLIDERS)}")
        if self.slider == "disk" and self.pusher != "point":
            raise ValueError("the disk takes the point pusher only")
        polygon = self.slider == "tee" or (self.slider_params or {}).get("shape") == "polygon"
        symmetric = bool(self.make_pusher().slider.mirror_symmetric) if polygon else True
        if self.symmetry is None:
            object.__setattr__(self, "symmetry", symmetric)
        elif self.symmetry and not symmetric:
            raise ValueError("the mirror symmetry (model §7) does not hold for this slider and face (it is not its "
                             "own mirror image about the face's normal): label it without (--no-symmetry)")  # fmt: skip
        if self.error_std is None:
            # The slider's own sampling (model §7, §11, §14), recorded resolved in the manifest.
            if polygon:
                std = float(self.make_pusher().slider.contact_error_std)
                object.__setattr__(self, "error_std", (*ERROR_STD[:3], std))
            else:
                object.__setattr__(self, "error_std", DISK_ERROR_STD if self.slider == "disk" else ERROR_STD)
        if self.error_scale is None:
            object.__setattr__(self, "error_scale", NO_ERROR_SCALE if symmetric else ASYMMETRIC_ERROR_SCALE)
        lo, hi = (float(v) for v in self.error_scale)
        if not (0.0 < lo <= hi):
            raise ValueError(f"error_scale must be 0 < lo <= hi, got {self.error_scale}")
        object.__setattr__(self, "error_scale", (lo, hi))

    def shards(self, split: str) -> int:
        n = self.n_train if split == "train" else self.n_val
        return (n + self.shard_size - 1) // self.shard_size

    def shard_count(self, split: str, index: int) -> int:
        n = self.n_train if split == "train" else self.n_val
        return min(self.shard_size, n - index * self.shard_size)

    def make_pusher(self) -> Any:
        """The labeller's ``PointPusher`` / ``LinePusher``: the named slider and the paper's
        pusher, with the overrides."""
        return label_settings.make_pusher(self.pusher, self.slider_params, self.pusher_params, base_slider=self.slider)

    def label_settings(self) -> dict[str, Any]:
        """The full label settings of this config (raises ``SettingsError`` if invalid)."""
        return label_settings.build(self.pusher, self.mpc, self.slider_params, self.pusher_params,
                                    base_slider=self.slider)  # fmt: skip


@dataclass
class ShardResult:
    split: str
    index: int
    columns: dict[str, np.ndarray] = field(default_factory=dict)
    seconds: float = 0.0


def sample_states(cfg: DatasetConfig, split: str, index: int) -> tuple[np.ndarray, np.ndarray]:
    """Times and world states of one shard (deterministic in ``(seed, split, index)``)."""
    import pushpy

    pusher = cfg.make_pusher()
    track = pushpy.Track.eight(radius=cfg.radius, speed=cfg.speed)
    n = cfg.shard_count(split, index)
    rng = np.random.default_rng([cfg.seed, 0 if split == "train" else 1, index])
    ts = rng.uniform(0.0, float(track.period or track.duration), n)
    xs_star, _ = track.nominal(ts, pusher)
    std = np.asarray(cfg.error_std)
    if tuple(cfg.error_scale or NO_ERROR_SCALE) == NO_ERROR_SCALE:
        scale = np.ones((n, 1))  # no draw: the stream of the datasets made before the factor
    else:
        lo, hi = cfg.error_scale  # type: ignore[misc]
        scale = np.exp(rng.uniform(np.log(lo), np.log(hi), n))[:, None]
    e = rng.normal(0.0, std, (n, 4)) * scale
    for _ in range(1000):
        bad = np.abs(xs_star[:, 3] + e[:, 3]) > pusher.p_max
        if not bad.any():
            break
        e[bad] = rng.normal(0.0, std, (int(bad.sum()), 4)) * scale[bad]
    c, s = np.cos(xs_star[:, 2]), np.sin(xs_star[:, 2])
    xs = xs_star.copy()
    xs[:, 0] += c * e[:, 0] - s * e[:, 1]
    xs[:, 1] += s * e[:, 0] + c * e[:, 1]
    xs[:, 2] = np.angle(np.exp(1j * (xs_star[:, 2] + e[:, 2])))
    xs[:, 3] += e[:, 3]
    return ts, xs


_HYBRID: dict[tuple[str, str, str | None], Any] = {}


def _labeller(cfg: DatasetConfig, search: str = "default", hint: str | None = None) -> Any:
    import pushpy

    track = pushpy.Track.eight(radius=cfg.radius, speed=cfg.speed)
    # States are sampled about the track's own nominal, so they are labelled there: no planned
    # lobe switch (model §16) moves the nominal under them.
    mpc = {**(cfg.mpc or {}), "plan_switches": False}
    return pushpy.HybridMpc(pusher=cfg.make_pusher(), track=track, search=search, model_path=hint, **mpc)


def resolve_hint(cfg: DatasetConfig, hint: str | os.PathLike[str] | None = "auto") -> str | None:
    """The classifier the searches of ``cfg`` start from (module docs), as a path, or None.

    ``"auto"``: the shipped model of the pusher and slider if it loads for the labeller's
    pusher and segments, else none. ``None`` or ``"none"``: none. A path must load
    (``pushpy.WeightsError`` otherwise); its training settings may differ from the
    labeller's, as a hint only changes the work."""
    if hint is None or str(hint) == "none":
        return None
    if str(hint) == "auto":
        import pushpy
        from pushpy.shipped import model_path

        path = model_path(cfg.pusher, cfg.slider)
        if not path.is_file():
            return None
        try:
            _labeller(cfg, hint=str(path))
        except pushpy.WeightsError:
            return None
        return str(path)
    _labeller(cfg, hint=str(hint))
    return str(hint)


def _hint_record(hint: str | None) -> dict[str, str] | None:
    if hint is None:
        return None
    return {"file": Path(hint).name, "sha256": hashlib.sha256(Path(hint).read_bytes()).hexdigest()}


def label_shard(cfg: DatasetConfig, split: str, index: int, search: str = "default", hint: str | None = None) -> ShardResult:
    """Labels one shard with the exact search (runs in a worker process or a Ray task).

    ``search="plain"`` labels with the search as it was before its refinements: the same
    labels, more QPs (for throughput comparisons; ``pushpy.bench``). ``hint``: the path of
    a classifier whose prediction each search tries first (``resolve_hint``); same labels,
    fewer QPs stopped in full."""
    import pushpy

    start = time.perf_counter()
    key = (json.dumps(_config_json(cfg), sort_keys=True), search, hint)
    if key not in _HYBRID:
        _HYBRID[key] = _labeller(cfg, search, hint)
    hybrid = _HYBRID[key]
    ts, xs = sample_states(cfg, split, index)
    out = hybrid.label_batch(ts, xs)
    feats, mirrored = hybrid.features(ts, xs, symmetry=cfg.symmetry)
    xs_star, _ = pushpy.Track.eight(radius=cfg.radius, speed=cfg.speed).nominal(ts, cfg.make_pusher())
    ew = xs - xs_star
    ew[:, 2] = np.angle(np.exp(1j * ew[:, 2]))
    cols = {
        "t": ts,
        "ex_world": ew[:, 0],
        "ey_world": ew[:, 1],
        "etheta": ew[:, 2],
        "ep": ew[:, 3],
        **{f"f{k}": feats[:, k] for k in range(4)},
        "mirrored": mirrored.astype(np.bool_),
        "label": np.array(["".join(str(int(m)) for m in row) for row in out["labels"]]),
        "objective": out["objective"],
        "nodes": out["nodes"].astype(np.int64),
        "status": out["status"],
    }
    return ShardResult(split, index, cols, time.perf_counter() - start)


def shard_path(out: Path, split: str, index: int) -> Path:
    return out / f"{split}-{index:05d}.parquet"


def shard_digest(cols: dict[str, np.ndarray]) -> str:
    """SHA-256 of a shard's contents, column by column in a fixed order."""
    h = hashlib.sha256()
    for name in COLUMNS:
        a = np.asarray(cols[name])
        h.update(name.encode())
        # Strings come back from parquet as object arrays: hash their text, never the pointers.
        h.update(a.astype("U").tobytes() if a.dtype.kind in "USO" else np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def write_shard(out: Path, res: ShardResult) -> str:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table({k: res.columns[k] for k in COLUMNS})
    path = shard_path(out, res.split, res.index)
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    pq.write_table(table, tmp, compression="zstd")
    os.replace(tmp, path)
    digest = shard_digest(res.columns)
    path.with_suffix(".sha256").write_text(digest + "\n")
    return digest


def read_shard(path: Path) -> dict[str, np.ndarray]:
    import pyarrow.parquet as pq

    t = pq.read_table(path)
    return {name: t.column(name).to_numpy(zero_copy_only=False) for name in COLUMNS}


def existing_digest(out: Path, split: str, index: int) -> str | None:
    """The digest of a complete, verified shard, or None (missing, corrupt or mismatched)."""
    path = shard_path(out, split, index)
    side = path.with_suffix(".sha256")
    if not (path.exists() and side.exists()):
        return None
    try:
        d = shard_digest(read_shard(path))
    except Exception:  # noqa: BLE001 - a corrupt shard is simply redone
        return None
    return d if d == side.read_text().strip() else None


def _run_pool(cfg: DatasetConfig, todo: list[tuple[str, int]], workers: int, hint: str | None) -> Iterable[ShardResult]:
    if workers <= 1:
        for split, i in todo:
            yield label_shard(cfg, split, i, hint=hint)
        return
    import multiprocessing as mp

    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
        futures = [ex.submit(label_shard, cfg, split, i, "default", hint) for split, i in todo]
        for f in futures:
            yield f.result()


def _run_ray(
    cfg: DatasetConfig, todo: list[tuple[str, int]], address: str | None, workers: int, hint: str | None
) -> Iterable[ShardResult]:
    import ray

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    started = False
    if not ray.is_initialized():
        if address:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        started = True
    try:
        task = ray.remote(num_cpus=1)(label_shard)
        refs = [task.remote(cfg, split, i, "default", hint) for split, i in todo]
        for r in refs:
            yield ray.get(r)
    finally:
        if started:
            ray.shutdown()


def generate(
    cfg: DatasetConfig,
    out: str | os.PathLike[str],
    *,
    executor: str = "pool",
    workers: int | None = None,
    ray_address: str | None = None,
    progress: bool = True,
    on_shard: Callable[[ShardResult], None] | None = None,
    hint: str | os.PathLike[str] | None = "auto",
) -> dict[str, Any]:
    """Generates (or resumes) a dataset; returns the manifest. ``hint``: as ``resolve_hint``.

    Raises:
        SettingsError: invalid label settings in ``cfg``.
        WeightsError: a ``hint`` path that does not load for the labeller.
        ValueError: ``out`` holds a dataset of another config, other label settings or
            another hint (the message names every differing key).
    """
    out = Path(out)
    settings = cfg.label_settings()
    hint = resolve_hint(cfg, hint)
    hint_rec = _hint_record(hint)
    manifest_path = out / "manifest.json"
    if manifest_path.exists():
        old = json.loads(manifest_path.read_text())
        found = {k: old[k] for k in ("config", "settings") if k in old}
        diffs = label_settings.differences(found, {"config": _config_json(cfg), "settings": settings})
        if old.get("hint") != hint_rec and any(old.get("shards", {})):
            was, now = (f"{r['file']} ({r['sha256'][:12]})" if r else "none" for r in (old.get("hint"), hint_rec))
            diffs.append(f"hint: labelled with {was}, now {now} (pass the same --hint)")
        if diffs:
            legacy = old.get("format_version") == 1
            note = " (a format 1 manifest: made before label settings were recorded)" if legacy else ""
            raise ValueError(f"{out} holds a dataset with other settings{note}: {'; '.join(diffs)}; use another --out")
    out.mkdir(parents=True, exist_ok=True)
    workers = workers or os.cpu_count() or 1
    digests: dict[str, str] = {}
    todo: list[tuple[str, int]] = []
    for split in ("train", "val"):
        for i in range(cfg.shards(split)):
            d = existing_digest(out, split, i)
            if d is None:
                todo.append((split, i))
            else:
                digests[f"{split}-{i:05d}"] = d
    _write_manifest(manifest_path, cfg, settings, digests, hint_rec, complete=False)
    total = sum(cfg.shard_count(s, i) for s, i in todo)
    bar = None
    if progress and total:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="label", desc=f"labelling {cfg.pusher}", smoothing=0.05)
    if executor == "pool":
        results = _run_pool(cfg, todo, workers, hint)
    elif executor == "ray":
        results = _run_ray(cfg, todo, ray_address, workers, hint)
    else:
        raise ValueError(f"unknown executor {executor!r}: use 'pool' or 'ray'")
    for res in results:
        digests[f"{res.split}-{res.index:05d}"] = write_shard(out, res)
        _write_manifest(manifest_path, cfg, settings, digests, hint_rec, complete=False)
        if bar is not None:
            bar.update(len(res.columns["t"]))
        if on_shard is not None:
            on_shard(res)
    if bar is not None:
        bar.close()
    return _write_manifest(manifest_path, cfg, settings, digests, hint_rec, complete=True)


def _config_json(cfg: DatasetConfig) -> dict[str, Any]:
    """The config as the manifest stores it (tuples as lists, as JSON reads them back).
    ``error_scale`` is left out when it draws no factor, so the manifests of the datasets
    made before it still resume."""
    d = json.loads(json.dumps(asdict(cfg)))
    if tuple(d.get("error_scale") or NO_ERROR_SCALE) == NO_ERROR_SCALE:
        d.pop("error_scale", None)
    return d


def _write_manifest(
    path: Path,
    cfg: DatasetConfig,
    settings: dict[str, Any],
    digests: dict[str, str],
    hint: dict[str, str] | None,
    *,
    complete: bool,
) -> dict[str, Any]:
    names = sorted(digests)
    h = hashlib.sha256()
    for n in names:
        h.update(f"{n}:{digests[n]}\n".encode())
    manifest = {
        "format_version": FORMAT_VERSION,
        "config": _config_json(cfg),
        "settings": settings,
        "hint": hint,
        "counts": {"train": cfg.n_train, "val": cfg.n_val},
        "shards": {n: digests[n] for n in names},
        "complete": complete and len(names) == cfg.shards("train") + cfg.shards("val"),
        "digest": h.hexdigest(),
    }
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(manifest, indent=2) + "\n")
    os.replace(tmp, path)
    return manifest


def load(out: str | os.PathLike[str], split: str) -> dict[str, np.ndarray]:
    """All shards of one split, concatenated in shard order."""
    out = Path(out)
    manifest = json.loads((out / "manifest.json").read_text())
    names = sorted(n for n in manifest["shards"] if n.startswith(split + "-"))
    parts = [read_shard(out / f"{n}.parquet") for n in names]
    if not parts:
        raise ValueError(f"{out} has no {split} shards")
    return {k: np.concatenate([p[k] for p in parts]) for k in COLUMNS}
