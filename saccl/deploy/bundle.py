"""The exported searcher folder: its files, its spec, and their checksums.

``python eval/export.py POLICY --out DIR`` writes (``saccl.deploy.export``)::

    DIR/actor.onnx            the actor, observation -> deterministic action in [-1, 1]^2 (ONNX, no pickle)
    DIR/parity.json           evaluation episodes recorded from the env-driven policy (saccl.deploy.parity)
    DIR/searcher.json         the spec: observation, speed and slide rules, belief settings, units, the policy
                              with its sha256, and the sha256 and size of every file above
    DIR/searcher.json.sha256  the spec's own checksum

``read_bundle`` checks the spec against its sidecar and every file against the spec before anything is
used, and reads each file once, so what was checked is what runs. A file changed after export (a byte of
the weights, a scaling constant in the spec) is refused with one ``error:`` line. The checksums catch
corruption and edits; they are not a signature: whoever can rewrite every file can rewrite the sums too.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from saccl.config import from_dict
from saccl.errors import ConfigError
from saccl.safeio import parse_json_bounded
from saccl.task.motion import SlideConfig, SpeedConfig, check_slide_rays
from saccl.task.observation import ObservationConfig

__all__ = ["BUNDLE_FORMAT", "FILES", "SLIDE_FORMAT", "Bundle", "file_entry", "read_bundle", "sha256_bytes"]

BUNDLE_FORMAT = "saccl-searcher-v1"
SLIDE_FORMAT = "saccl-searcher-v2"
"""The format of a spec whose slide is on (``SlideConfig``): a reader that knows only v1 refuses it rather
than drive without the slide that its parity episodes were recorded with."""
SPEC = "searcher.json"
FILES = ("actor.onnx", "parity.json")
_MAX_BYTES = {"actor.onnx": 64 << 20, "parity.json": 64 << 20, SPEC: 1 << 20}
_SPEC_KEYS = ("format", "observation", "speed", "control_period_s", "observation_dim", "action_dim", "files")


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def file_entry(data: bytes) -> dict[str, Any]:
    return {"sha256": sha256_bytes(data), "bytes": len(data)}


@dataclass(frozen=True)
class Bundle:
    """A checked exported folder: the spec, the configs it names, and the bytes of its files."""

    folder: Path
    spec: dict[str, Any]
    observation: ObservationConfig
    speed: SpeedConfig
    slide: SlideConfig
    actor_onnx: bytes
    parity_json: bytes | None

    @property
    def control_period_s(self) -> float:
        return float(self.spec["control_period_s"])


def _read(path: Path, limit: int) -> bytes:
    try:
        with open(path, "rb") as f:
            data = f.read(limit + 1)
    except FileNotFoundError:
        raise ConfigError(
            "missing (not an exported searcher folder? python eval/export.py POLICY --out DIR)",
            source=str(path),
        ) from None
    except OSError as err:
        raise ConfigError(f"cannot read: {err.strerror or err}", source=str(path)) from None
    if len(data) > limit:
        raise ConfigError(f"larger than {limit} bytes", source=str(path))
    return data


def read_bundle(folder: str | Path, *, parity: bool = True) -> Bundle:
    """Read and check ``folder``; ``ConfigError`` naming the file on any mismatch. ``parity=False`` skips
    the recorded episodes (a robot does not need them), but a present file is still checked."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ConfigError(
            "not a folder (an exported searcher is a folder: eval/export.py --out DIR)", source=str(folder)
        )
    spec_path = folder / SPEC
    raw = _read(spec_path, _MAX_BYTES[SPEC])
    side = _read(folder / (SPEC + ".sha256"), 4096).decode("ascii", "replace").split()
    if not side or side[0] != sha256_bytes(raw):
        raise ConfigError(
            "checksum mismatch with searcher.json.sha256: the spec was changed after export; re-export it",
            source=str(spec_path),
        )
    try:
        spec = parse_json_bounded(raw.decode("utf-8"), str(spec_path))
    except UnicodeDecodeError:
        raise ConfigError("not UTF-8 text", source=str(spec_path)) from None
    if not isinstance(spec, dict) or spec.get("format") not in (BUNDLE_FORMAT, SLIDE_FORMAT):
        got = spec.get("format") if isinstance(spec, dict) else type(spec).__name__
        raise ConfigError(
            f"not a {BUNDLE_FORMAT} or {SLIDE_FORMAT} spec (format {got!r})", source=str(spec_path)
        )
    missing = [k for k in _SPEC_KEYS if k not in spec]
    if missing:
        raise ConfigError(f"spec lacks {', '.join(missing)}", source=str(spec_path))
    try:
        observation = from_dict(ObservationConfig, spec["observation"], "observation")
        speed = from_dict(SpeedConfig, spec["speed"], "speed")
        slide = from_dict(SlideConfig, spec.get("slide", {}), "slide")  # absent in bundles before 2026-12-25
    except ConfigError as err:
        raise err.in_file(spec_path) from None
    if (slide.clearance_m > 0) != (spec["format"] == SLIDE_FORMAT):
        raise ConfigError(
            f"format {spec['format']!r} with slide.clearance_m {slide.clearance_m}: the slide is on exactly in "
            f"{SLIDE_FORMAT}",
            source=str(spec_path),
        )
    try:
        check_slide_rays(slide, observation.n_ranges, observation.range_max_m)
    except ConfigError as err:
        raise err.in_file(spec_path) from None
    files = spec["files"]
    if not isinstance(files, dict) or not all(isinstance(e, dict) for e in files.values()):
        raise ConfigError("files: expected a mapping of file name to {sha256, bytes}", source=str(spec_path))
    if spec["observation_dim"] != observation.size() or spec["action_dim"] != 2:
        raise ConfigError(
            f"observation_dim {spec['observation_dim']} / action_dim {spec['action_dim']} do not match the "
            f"observation ({observation.size()}) and the 2-D action",
            source=str(spec_path),
        )
    data: dict[str, bytes | None] = {}
    for name in FILES:
        entry = files.get(name)
        path = folder / name
        if entry is None or (name == "parity.json" and not parity and not path.exists()):
            if name == "actor.onnx":
                raise ConfigError("spec lists no actor.onnx", source=str(spec_path))
            data[name] = None
            continue
        blob = _read(path, _MAX_BYTES[name])
        if len(blob) != entry.get("bytes") or sha256_bytes(blob) != entry.get("sha256"):
            raise ConfigError(
                "checksum mismatch with searcher.json: the file was changed after export; re-export it",
                source=str(path),
            )
        data[name] = blob
    return Bundle(folder, spec, observation, speed, slide, data["actor.onnx"], data["parity.json"])


def write_spec(folder: Path, spec: dict[str, Any]) -> None:
    """Write ``spec`` and its sidecar (the export's last step: a folder without both is not a bundle)."""
    from saccl.safeio import atomic_write_text

    text = json.dumps(spec, indent=2, allow_nan=False) + "\n"
    atomic_write_text(folder / SPEC, text)
    atomic_write_text(folder / (SPEC + ".sha256"), f"{sha256_bytes(text.encode('utf-8'))}  {SPEC}\n")
