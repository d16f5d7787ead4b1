"""Write, read and validate mode-network weight files (safetensors).

The format is defined in ``crates/pushcore/src/mlp.rs`` (module docs) and mirrored here:

* every tensor little-endian F32: ``norm.mean`` [n], ``norm.std`` [n] (``n`` 4, the
  tracking error, or 5, and the turn direction), and for
  ``architecture = "shared"`` ``trunk.{0,1,2}.weight`` [32,n] / [50,32] / [50,50] with
  biases [32] / [50] / [50] and ``head.weight`` [24,50], ``head.bias`` [24]; for
  ``"per_segment"`` the same trunk under ``seg{k}.`` (k = 0..7) with ``seg{k}.head.weight``
  [3,50], ``seg{k}.head.bias`` [3]. No other tensors; all values finite; ``norm.std`` > 0.
* ``__metadata__`` (strings, no other keys): ``format = "pushpy-modes"``,
  ``format_version = "2"``, ``pusher`` ("point" | "line"), ``architecture``,
  ``hidden = "32,50,50"``, ``segments`` (8 positive integers, e.g. "1,5,5,5,5,5,5,4"),
  ``mode_order = "stick,slide_left,slide_right"``, ``symmetry`` ("true" | "false"),
  ``dataset_digest`` (hex), optional ``train_report`` (JSON), and the label settings
  (``trainer.settings``) as JSON objects: ``mpc_settings`` (its ``pusher`` and ``segments``
  must equal the keys above), ``slider_params``, ``pusher_params`` (its ``kind`` must equal
  ``pusher``). Version ``"1"`` files, from before label settings were recorded, are still
  read (``WeightsMeta.labelled_with`` is None) and must not hold the three keys; learned
  controllers refuse them unless overridden, and :func:`retag` records their settings.

Reading (:func:`load_numpy`) needs numpy only and checks the label settings' structure; the
Rust reader also parses them into its types and validates their values, and :func:`export`
and :func:`retag` validate them through the bindings before writing, so a file this module
writes loads in Rust. The container is written by :func:`serialize` rather than the
``safetensors`` package, whose metadata order varies from run to run: the same net and
settings always give the same bytes.

``python -m trainer.export --retag MODEL [MODEL ...] --settings paper|default|MANIFEST
[--slider square|disk]`` rewrites only the metadata of existing files with the given label
settings.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from trainer.model import ModeNet

FORMAT = "pushpy-modes"
FORMAT_VERSION = "2"
#: The version before label settings were recorded; still read.
LEGACY_FORMAT_VERSION = "1"
MODE_ORDER = "stick,slide_left,slide_right"
HIDDEN = (32, 50, 50)
N_INPUT = 4
N_SEGMENTS = 8
N_MODES = 3
PAPER_SEGMENTS = (1, 5, 5, 5, 5, 5, 5, 4)
#: Metadata key of each part of the label settings (``trainer.settings``).
LABEL_METADATA = {"mpc": "mpc_settings", "slider": "slider_params", "pusher": "pusher_params"}
KNOWN_METADATA = frozenset(
    {
        "format",
        "format_version",
        "pusher",
        "architecture",
        "hidden",
        "segments",
        "mode_order",
        "symmetry",
        "dataset_digest",
        "train_report",
        *LABEL_METADATA.values(),
    }
)


class WeightsError(ValueError):
    """A weights file is invalid. The subclasses mirror Rust's ``WeightsError`` variants."""


class Truncated(WeightsError):
    """The file ends before the length its header declares."""


class Corrupt(WeightsError):
    """Not a valid safetensors container."""


class UnsupportedVersion(WeightsError):
    """``format_version`` is not one this code reads."""


class MissingMetadata(WeightsError):
    """A required metadata key is absent."""


class UnknownMetadata(WeightsError):
    """A metadata key the format does not define."""


class MetadataMismatch(WeightsError):
    """A metadata value differs from what the caller or the format requires."""


class InvalidMetadata(WeightsError):
    """A metadata value outside its allowed set."""


class InvalidLabelSettings(WeightsError):
    """A label-settings key that is not a JSON object or disagrees with the file's other keys."""


class MissingTensor(WeightsError):
    """A required tensor is absent."""


class UnknownTensor(WeightsError):
    """A tensor the format does not define."""


class WrongShape(WeightsError):
    """A tensor with the wrong shape."""


class WrongDtype(WeightsError):
    """A tensor that is not F32."""


class NonFinite(WeightsError):
    """A tensor with NaN or infinite values."""


class BadNormalisation(WeightsError):
    """A ``norm.std`` entry that is not > 0."""


@dataclass(frozen=True)
class WeightsMeta:
    """The validated metadata of a weights file."""

    pusher: str
    architecture: str
    segments: tuple[int, ...]
    symmetry: bool
    dataset_digest: str
    train_report: Any | None
    format_version: int = 2
    #: ``{"mpc": .., "slider": .., "pusher": ..}``, None for a version 1 file.
    labelled_with: dict[str, Any] | None = None


def expected_shapes(architecture: str, n_input: int = N_INPUT) -> dict[str, tuple[int, ...]]:
    """Every tensor of a file with this architecture and input width (4: the tracking error;
    5: and the turn direction) and its shape, in reading order."""
    if architecture not in ("shared", "per_segment"):
        raise ValueError(f"unknown architecture {architecture!r}")
    if n_input not in (N_INPUT, N_INPUT + 1):
        raise ValueError(f"unknown input width {n_input!r}")
    shapes: dict[str, tuple[int, ...]] = {"norm.mean": (n_input,), "norm.std": (n_input,)}
    nets = [("", N_SEGMENTS * N_MODES)] if architecture == "shared" else [(f"seg{k}.", N_MODES) for k in range(N_SEGMENTS)]
    widths = (n_input, *HIDDEN)
    for prefix, n_head in nets:
        for j in range(len(HIDDEN)):
            shapes[f"{prefix}trunk.{j}.weight"] = (widths[j + 1], widths[j])
            shapes[f"{prefix}trunk.{j}.bias"] = (widths[j + 1],)
        shapes[f"{prefix}head.weight"] = (n_head, HIDDEN[-1])
        shapes[f"{prefix}head.bias"] = (n_head,)
    return shapes


def _join(v: Sequence[int]) -> str:
    return ",".join(str(int(x)) for x in v)


def _dumps(v: Any) -> str:
    return json.dumps(v, sort_keys=True, separators=(",", ":"), allow_nan=False)


def label_metadata(labelled_with: Mapping[str, Any], pusher: str) -> dict[str, str]:
    """The metadata entries of label settings, validated through the bindings (so that Rust
    will read them) and in full."""
    from trainer import settings as label_settings

    full = label_settings.validate(labelled_with, pusher)
    return {key: _dumps(full[part]) for part, key in LABEL_METADATA.items()}


def serialize(tensors: Mapping[str, np.ndarray], metadata: Mapping[str, str]) -> bytes:
    """A safetensors container of F32 ``tensors``, byte-for-byte reproducible.

    Header keys are sorted, tensors stored in name order (the order ``safetensors`` itself
    uses for equal dtypes), the header padded with spaces to a multiple of 8 bytes.
    """
    header: dict[str, Any] = {"__metadata__": dict(sorted(metadata.items()))}
    chunks = []
    offset = 0
    for name in sorted(tensors):
        arr = np.ascontiguousarray(tensors[name], dtype="<f4")
        raw = arr.tobytes()
        header[name] = {"dtype": "F32", "shape": list(arr.shape), "data_offsets": [offset, offset + len(raw)]}
        chunks.append(raw)
        offset += len(raw)
    text = json.dumps(header, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 8)
    return len(text).to_bytes(8, "little") + text + b"".join(chunks)


def export(
    net: ModeNet,
    path: str | os.PathLike[str],
    *,
    pusher: str,
    symmetry: bool,
    dataset_digest: str,
    labelled_with: Mapping[str, Any],
    report: Mapping[str, Any] | None = None,
    segments: Sequence[int] = PAPER_SEGMENTS,
) -> None:
    """Writes ``net`` to ``path`` atomically (temporary file + ``os.replace``).

    ``labelled_with`` are the label settings of its training set (``trainer.settings``; a
    dataset manifest's ``settings``). Parameters are stored as F32 (a float64 net is
    rounded). The bytes are validated with :func:`load_bytes` before anything is written, so
    an invalid net (NaN weights, bad normalisation, wrong widths) raises
    :class:`WeightsError`, and invalid settings ``SettingsError``, and ``path`` stays untouched.
    """
    import torch

    if tuple(net.hidden) != HIDDEN:
        raise MetadataMismatch(f"hidden widths {net.hidden} != {HIDDEN}")
    metadata = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "pusher": pusher,
        "architecture": net.architecture,
        "hidden": _join(HIDDEN),
        "segments": _join(segments),
        "mode_order": MODE_ORDER,
        "symmetry": "true" if symmetry else "false",
        "dataset_digest": dataset_digest,
        **label_metadata(labelled_with, pusher),
    }
    if report is not None:
        metadata["train_report"] = json.dumps(report, sort_keys=True, allow_nan=False)
    with torch.no_grad():
        tensors = {
            name: np.ascontiguousarray(t.detach().cpu().to(torch.float32).numpy()) for name, t in net.file_tensors().items()
        }
    data = serialize(tensors, metadata)
    load_bytes(data, expect_pusher=pusher, expect_segments=segments)
    _write_atomic(Path(path), data)


def _write_atomic(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o644)  # mkstemp's 0600 would make the shipped weights private
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load_numpy(
    path: str | os.PathLike[str],
    expect_pusher: str | None = None,
    expect_segments: Sequence[int] | None = None,
) -> tuple[dict[str, np.ndarray], WeightsMeta]:
    """Reads and validates a weights file as Rust's ``Mlp::load`` does.

    Returns the tensors (float32 arrays under their file names) and the metadata. Raises a
    :class:`WeightsError` subclass on any defect; ``expect_pusher`` / ``expect_segments``,
    when given, must equal the file's.
    """
    return load_bytes(Path(path).read_bytes(), expect_pusher, expect_segments)


def _parse(data: bytes) -> tuple[dict[str, Any], dict[str, str], bytes]:
    """Splits a safetensors container into tensor infos, metadata and the data section."""
    if len(data) < 8:
        raise Truncated(f"{len(data)} bytes, need at least 8")
    n = int.from_bytes(data[:8], "little")
    if 8 + n > len(data):
        raise Truncated(f"{len(data)} bytes, header declares at least {8 + n}")
    body = data[8 + n :]
    try:
        header = json.loads(data[8 : 8 + n].decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        raise Corrupt(f"invalid header: {e}") from None
    if not isinstance(header, dict):
        raise Corrupt("header is not a JSON object")
    raw_meta = header.pop("__metadata__", None) or {}
    if not isinstance(raw_meta, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in raw_meta.items()):
        raise Corrupt("__metadata__ must map strings to strings")
    infos: dict[str, Any] = {}
    for name, info in header.items():
        try:
            dtype = info["dtype"]
            shape = tuple(info["shape"])
            start, end = info["data_offsets"]
        except (TypeError, KeyError, ValueError):
            raise Corrupt(f"invalid entry for tensor {name!r}") from None
        ints = (*shape, start, end)
        if not isinstance(dtype, str) or not all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in ints):
            raise Corrupt(f"invalid entry for tensor {name!r}")
        infos[name] = (dtype, shape, start, end)
    if any(end > len(body) or start > len(body) for _, _, start, end in infos.values()):
        raise Truncated("tensor offsets run past the end of the file")
    itemsize = {"F32": 4, "F64": 8, "F16": 2, "BF16": 2, "I64": 8, "I32": 4, "U8": 1}
    pos = 0
    for name, (dtype, shape, start, end) in sorted(infos.items(), key=lambda kv: kv[1][2:]):
        if start != pos or end < start:
            raise Corrupt(f"invalid offsets for tensor {name!r}")
        if dtype in itemsize and end - start != math.prod(shape) * itemsize[dtype]:
            raise Corrupt(f"size of tensor {name!r} does not match its shape")
        pos = end
    if pos != len(body):
        raise Corrupt("tensor data does not cover the file exactly")
    return infos, raw_meta, body


def load_bytes(
    data: bytes,
    expect_pusher: str | None = None,
    expect_segments: Sequence[int] | None = None,
) -> tuple[dict[str, np.ndarray], WeightsMeta]:
    """:func:`load_numpy` on bytes held in memory."""
    infos, md, body = _parse(data)

    unknown = sorted(set(md) - KNOWN_METADATA)
    if unknown:
        raise UnknownMetadata(unknown[0])

    def get(key: str) -> str:
        if key not in md:
            raise MissingMetadata(key)
        return md[key]

    def require(key: str, expected: str) -> None:
        if get(key) != expected:
            raise MetadataMismatch(f"{key} is {md[key]!r}, expected {expected!r}")

    require("format", FORMAT)
    version = get("format_version")
    if version not in (FORMAT_VERSION, LEGACY_FORMAT_VERSION):
        raise UnsupportedVersion(f"{version!r} (this build reads {LEGACY_FORMAT_VERSION!r} and {FORMAT_VERSION!r})")
    pusher = get("pusher")
    if expect_pusher is not None:
        require("pusher", expect_pusher)
    elif pusher not in ("point", "line"):
        raise InvalidMetadata(f"pusher {pusher!r} must be 'point' or 'line'")
    seg_str = get("segments")
    parts = seg_str.split(",")
    if len(parts) != N_SEGMENTS or not all(p.isascii() and p.isdigit() and str(int(p)) == p and int(p) > 0 for p in parts):
        raise InvalidMetadata(f"segments {seg_str!r} must be 8 comma-separated positive integers")
    segments = tuple(int(p) for p in parts)
    if expect_segments is not None and segments != tuple(int(s) for s in expect_segments):
        raise MetadataMismatch(f"segments is {seg_str!r}, expected {_join(expect_segments)!r}")
    require("hidden", _join(HIDDEN))
    require("mode_order", MODE_ORDER)
    architecture = get("architecture")
    if architecture not in ("shared", "per_segment"):
        raise InvalidMetadata(f"architecture {architecture!r} must be 'shared' or 'per_segment'")
    symmetry_str = get("symmetry")
    if symmetry_str not in ("true", "false"):
        raise InvalidMetadata(f"symmetry {symmetry_str!r} must be 'true' or 'false'")
    digest = get("dataset_digest")
    if not digest or any(c not in "0123456789abcdefABCDEF" for c in digest):
        raise InvalidMetadata(f"dataset_digest {digest!r} must be a non-empty hex string")
    report = None
    if "train_report" in md:
        try:
            report = json.loads(md["train_report"])
        except json.JSONDecodeError:
            raise InvalidMetadata("train_report must be a JSON document") from None
    labelled_with = _read_label_settings(md, version, pusher, segments, get)

    params: dict[str, np.ndarray] = {}
    # The input width as the normalisation declares it (4, or 5 with the turn direction).
    n_input = N_INPUT + 1 if "norm.mean" in infos and tuple(infos["norm.mean"][1]) == (N_INPUT + 1,) else N_INPUT
    for name, shape in expected_shapes(architecture, n_input).items():
        if name not in infos:
            raise MissingTensor(name)
        dtype, found, start, end = infos[name]
        if dtype != "F32":
            raise WrongDtype(f"{name} has dtype {dtype}, expected F32")
        if found != shape:
            raise WrongShape(f"{name} has shape {list(found)}, expected {list(shape)}")
        arr = np.frombuffer(body, dtype="<f4", count=math.prod(shape), offset=start)
        arr = arr.reshape(shape).astype(np.float32)
        if not np.isfinite(arr).all():
            raise NonFinite(name)
        params[name] = arr
        if name == "norm.std" and not (arr > 0).all():
            i = int(np.argmin(arr > 0))
            raise BadNormalisation(f"norm.std[{i}] = {arr[i]} must be > 0")
    extra = sorted(set(infos) - set(params))
    if extra:
        raise UnknownTensor(extra[0])
    meta = WeightsMeta(
        pusher=pusher,
        architecture=architecture,
        segments=segments,
        symmetry=symmetry_str == "true",
        dataset_digest=digest,
        train_report=report,
        format_version=int(version),
        labelled_with=labelled_with,
    )
    return params, meta


def _read_label_settings(
    md: Mapping[str, str], version: str, pusher: str, segments: tuple[int, ...], get: Any
) -> dict[str, Any] | None:
    """The label settings of a file, checked for structure and consistency with its other
    keys (the Rust reader also parses them into its types and validates their values)."""
    if version == LEGACY_FORMAT_VERSION:
        if any(k in md for k in LABEL_METADATA.values()):
            raise InvalidMetadata(
                "format_version '1' files hold no label settings (mpc_settings, slider_params, pusher_params); "
                "a file recording them is version 2"
            )
        return None
    out: dict[str, Any] = {}
    for part, key in LABEL_METADATA.items():
        try:
            doc = json.loads(get(key))
        except json.JSONDecodeError as e:
            raise InvalidLabelSettings(f"{key} is not JSON ({e})") from None
        if not isinstance(doc, dict):
            raise InvalidLabelSettings(f"{key} must be a JSON object, got {type(doc).__name__}")
        out[part] = doc
    # Missing fields take the Rust types' serde defaults: pusher "point", the paper's segments.
    mpc_pusher = out["mpc"].get("pusher", "point")
    if mpc_pusher != pusher:
        raise InvalidLabelSettings(f"mpc_settings: its pusher is {mpc_pusher!r}, the file's {pusher!r}")
    mpc_segments = out["mpc"].get("segments", list(PAPER_SEGMENTS))
    if not isinstance(mpc_segments, list) or tuple(mpc_segments) != segments:
        raise InvalidLabelSettings(f"mpc_settings: its segments are {mpc_segments!r}, the file's {list(segments)}")
    kind = out["pusher"].get("kind", "point")
    if kind != pusher:
        raise InvalidLabelSettings(f"pusher_params: its kind is {kind!r}, the file's {pusher!r}")
    return out


def numpy_logits(params: Mapping[str, np.ndarray], meta: WeightsMeta, e: np.ndarray) -> np.ndarray:
    """Reference forward pass in float64: segment-major logits [B, 24] for features [B, 4]."""
    e = np.atleast_2d(np.asarray(e, dtype=np.float64))
    p = {k: np.asarray(v, dtype=np.float64) for k, v in params.items()}
    z0 = (e - p["norm.mean"]) / p["norm.std"]

    def net(prefix: str) -> np.ndarray:
        z = z0
        for j in range(len(HIDDEN)):
            z = np.maximum(z @ p[f"{prefix}trunk.{j}.weight"].T + p[f"{prefix}trunk.{j}.bias"], 0.0)
        return z @ p[f"{prefix}head.weight"].T + p[f"{prefix}head.bias"]

    if meta.architecture == "shared":
        return net("")
    return np.concatenate([net(f"seg{k}.") for k in range(N_SEGMENTS)], axis=1)


def retag(path: str | os.PathLike[str], labelled_with: Mapping[str, Any], *, note: str | None = None) -> bytes:
    """Rewrites the metadata of the weights file ``path`` to version 2 with the label settings
    ``labelled_with``, atomically; returns the new bytes.

    Every tensor keeps its bytes (checked); every other key keeps its value, except that a
    JSON-object ``train_report`` records ``note`` (e.g. where the settings come from) under
    ``"retagged_with"``. The result is a pure function of the tensors, the other keys and the
    settings, so retagging twice, or retagging a file that already records these settings,
    gives the same bytes.
    """
    path = Path(path)
    data = path.read_bytes()
    params, meta = load_bytes(data)
    _, md, body = _parse(data)
    metadata = {k: v for k, v in md.items() if k not in LABEL_METADATA.values()}
    metadata["format_version"] = FORMAT_VERSION
    metadata.update(label_metadata(labelled_with, meta.pusher))
    if note is not None and isinstance(meta.train_report, dict):
        metadata["train_report"] = json.dumps({**meta.train_report, "retagged_with": note}, sort_keys=True,
                                              allow_nan=False)  # fmt: skip
    new = serialize(params, metadata)
    _, _, new_body = _parse(new)
    if new_body != body:
        raise Corrupt(f"{path}: its tensors are not stored in the canonical order; retag would move them")
    load_bytes(new, expect_pusher=meta.pusher, expect_segments=meta.segments)
    if new != data:
        _write_atomic(path, new)
    return new


def _settings_arg(value: str, pusher: str, slider: str = "square") -> tuple[dict[str, Any], str]:
    """Label settings named on the command line: a preset (on the named slider), or a
    dataset's manifest.json."""
    from trainer import settings as label_settings

    if value in label_settings.PRESETS:
        return label_settings.preset(pusher, value, slider), value if slider == "square" else f"{value} ({slider})"
    if not Path(value).is_file():
        raise ValueError(f"--settings {value!r} is neither a preset ({', '.join(label_settings.PRESETS)}) nor a file")
    manifest = json.loads(Path(value).read_text())
    if "settings" not in manifest:
        raise ValueError(f"{value} records no label settings")
    if manifest.get("config", {}).get("pusher") != pusher:
        raise ValueError(f"{value} is a dataset for the {manifest.get('config', {}).get('pusher')!r} pusher, not {pusher!r}")
    return manifest["settings"], f"manifest {manifest.get('digest', value)}"


def main(argv: Sequence[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m trainer.export", description=__doc__.split("\n\n")[0])
    p.add_argument("--retag", nargs="+", required=True, metavar="MODEL", help="weights files to rewrite in place")
    p.add_argument("--settings", required=True, metavar="paper|default|MANIFEST",
                   help="the label settings to record: a preset, or a dataset's manifest.json")  # fmt: skip
    p.add_argument("--slider", choices=["square", "disk"], default="square",
                   help="the paper slider of a preset (model §1 / §11)")  # fmt: skip
    args = p.parse_args(argv)
    for model in args.retag:
        pusher = load_numpy(model)[1].pusher
        settings, source = _settings_arg(args.settings, pusher, args.slider)
        before = Path(model).read_bytes()
        after = retag(model, settings, note=source)
        print(f"{model}: {'unchanged' if after == before else 'retagged'} ({pusher} pusher, settings {source})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
