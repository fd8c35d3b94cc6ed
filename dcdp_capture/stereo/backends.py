"""One constructor for every disparity backend dcdp offers (build-gt and `dcdp disparity` use it).

    get_backend("sgbm" | "sgbm-raw" | "shipped" | PATH | "fused[:PATH]", device="cpu").disparity(left, right, max_disp)
        -> (disparity (H, W) float32 >= 0, dense and finite; confidence (H, W) float32 in [0, 1])
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ..devices import torch_device
from ..errors import DcdpError

SHIPPED_NAME = "stereo_dcdp-stereo-s2.pt"  # under dcdp_capture/weights/ (docs/stereo.md: how it was made)


class DisparityBackend(Protocol):
    """What build-gt and ``dcdp disparity`` need of a stereo method."""

    name: str
    # confidence = exp(-|disagreement| / lr_sigma_px) in px of the input; None: not a px disagreement
    lr_sigma_px: float | None

    @property
    def identity(self) -> str:
        """What its results depend on (build-gt's resume keys)."""
        ...

    def disparity(self, left: np.ndarray, right: np.ndarray, max_disp: int = 256) -> tuple[np.ndarray, np.ndarray]:
        """left, right (H, W[, 3]) rectified -> (disparity (H, W) float32 >= 0 dense, confidence (H, W) in [0, 1])."""
        ...


def shipped_weights() -> Path | None:
    """The bundled weights file, or None in an installation without it."""
    try:
        path = resources.files("dcdp_capture") / "weights" / SHIPPED_NAME
    except (ModuleNotFoundError, FileNotFoundError):
        return None
    return Path(str(path)) if path.is_file() else None


def _check_pair(left: np.ndarray, right: np.ndarray) -> None:
    if left.shape[:2] != right.shape[:2]:
        raise DcdpError(f"left and right images differ in size ({left.shape[1]}x{left.shape[0]} vs {right.shape[1]}x{right.shape[0]}).")


@dataclass
class SgbmBackend:
    wls: bool = True
    name: str = "sgbm"
    lr_sigma_px: float | None = field(default=None, init=False)  # its confidence (WLS map) is no px disagreement

    @property
    def identity(self) -> str:
        """What its results depend on (build-gt's resume keys): the method and the code's revision."""
        from .sgbm import REVISION

        return f"{self.name}:r{REVISION}"

    def disparity(self, left: np.ndarray, right: np.ndarray, max_disp: int = 256) -> tuple[np.ndarray, np.ndarray]:
        from .sgbm import sgbm_disparity

        _check_pair(left, right)
        return sgbm_disparity(left, right, max_disp, wls=self.wls)


@dataclass
class NetworkBackend:
    path: Path | None
    device: str = "cpu"
    strip_pixels: float = 4e6
    iters: tuple[int, ...] | None = None  # (N8, N4[, N2]) refinement steps; None: the checkpoint's config
    flip_check: bool = False  # a third pass on the upside-down pair (infer.predict): mean disparity, stricter confidence
    check_half_level: bool = True  # False: the check passes (left-right, upside-down) skip the 1/2 level
    model: Any = None  # a network in memory (an adapted copy); None: loaded from ``path``
    name: str = field(init=False)
    lr_sigma_px: float = field(default=1.0, init=False)  # confidence = exp(-|dL - dR| / lr_sigma_px); set from infer

    def __post_init__(self) -> None:
        from .checkpoint import load_model
        from .infer import LR_SIGMA_PX

        self.lr_sigma_px = LR_SIGMA_PX
        if self.model is None:
            self.model = load_model(self.path)
        self.name = f"{self.model.cfg.name}:{self.path if self.path is not None else 'in memory'}"
        self.model.to(torch_device(self.device))

    @property
    def identity(self) -> str:
        """What its results depend on: the weights' content, not their path (new shipped weights rebuild)."""
        steps = "" if self.iters is None else ":iters" + ",".join(map(str, self.iters))
        checks = (":flip" if self.flip_check else "") + ("" if self.check_iters is None else ":checks-no-half")
        return f"{self.model.cfg.name}:sha256:{self.weights_sha256}{steps}{checks}"

    @property
    def has_half_level(self) -> bool:
        return self.model.cfg.iters2 > 0 and (self.iters is None or len(self.iters) < 3 or self.iters[2] > 0)

    @property
    def check_iters(self) -> tuple[int, ...] | None:
        """The check passes' refinement steps: None (the plain pass's), or those without the 1/2 level."""
        if self.check_half_level or not self.has_half_level:
            return None
        cfg = self.model.cfg
        n8, n4 = (self.iters or (cfg.iters8, cfg.iters4))[:2]
        return (n8, n4, 0)

    @property
    def weights_sha256(self) -> str:
        """The weights file's hash, or (a network in memory) the hash of its state dict's bytes."""
        if self.path is not None:
            from ..fsutil import sha256_file

            return sha256_file(self.path)
        import hashlib

        h = hashlib.sha256()
        for k, v in sorted(self.model.state_dict().items()):
            h.update(k.encode())
            h.update(v.detach().cpu().contiguous().numpy().tobytes())
        return h.hexdigest()

    def disparity(self, left: np.ndarray, right: np.ndarray, max_disp: int = 256) -> tuple[np.ndarray, np.ndarray]:
        from .infer import predict

        _check_pair(left, right)
        disp, conf = predict(self.model, left, right, max_disp, device=self.device, strip_pixels=self.strip_pixels,
                             iters=self.iters, flip_check=self.flip_check, check_iters=self.check_iters)
        return disp, conf


def get_backend(
    model: str = "shipped", device: str = "cpu", iters: tuple[int, ...] | None = None, flip_check: bool = False,
    check_half_level: bool = True, min_texture: float | None = None,
) -> DisparityBackend:
    """``sgbm`` (SGBM + WLS), ``sgbm-raw`` (no WLS), ``shipped`` (bundled weights), a checkpoint path,
    or ``fused`` / ``fused:PATH`` (SGBM and that network together, stereo/fused.py).

    ``iters`` (N8, N4[, N2]): a network's refinement steps per level (None: its checkpoint's).
    ``flip_check``: a network's third, upside-down pass (infer.predict); SGBM ignores it.
    ``check_half_level``: False runs a network's check passes without its 1/2 level (NetworkBackend).
    ``min_texture``: fused's grey std below which SGBM never wins a disagreement (None: [gt] min_texture's default).
    """
    if iters is not None and model in ("sgbm", "sgbm-raw"):
        raise DcdpError(f"refinement steps (--iters) apply to the network, not to '{model}'.")
    if model == "sgbm":
        return SgbmBackend(wls=True)
    if model == "sgbm-raw":
        return SgbmBackend(wls=False, name="sgbm-raw")
    if model == "fused" or model.startswith("fused:"):
        from .fused import FusedBackend

        network = network_backend(model.partition(":")[2] or "shipped", device, iters, flip_check, check_half_level)
        return FusedBackend(network) if min_texture is None else FusedBackend(network, min_texture=min_texture)
    return network_backend(model, device, iters, flip_check, check_half_level)


def network_backend(model: str, device: str = "cpu", iters: tuple[int, ...] | None = None, flip_check: bool = False,
                    check_half_level: bool = True) -> NetworkBackend:
    """``shipped`` or a checkpoint path -> the network backend."""
    if model == "shipped":
        path = shipped_weights()
        if path is None:
            raise DcdpError(
                "no trained stereo weights are bundled with this dcdp yet; use --stereo-model sgbm or a checkpoint PATH "
                "(train one with `dcdp stereo train`)."
            )
        return NetworkBackend(path, device, iters=iters, flip_check=flip_check, check_half_level=check_half_level)
    return NetworkBackend(Path(model), device, iters=iters, flip_check=flip_check, check_half_level=check_half_level)
