"""Export a trained actor to TorchScript and ONNX, with the observation/action contract beside the files."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from hilma.storage import atomic_write_json


def export_actor(actor, out_dir: Path, contract: dict[str, Any]) -> dict[str, str]:
    """actor: rsl-rl MLPModel. Writes policy.pt (TorchScript), policy.onnx, policy_contract.json."""
    out_dir.mkdir(parents=True, exist_ok=True)
    actor = actor.to("cpu").eval()
    jit = torch.jit.script(actor.as_jit())
    jit.save(str(out_dir / "policy.pt"))
    onnx_model = actor.as_onnx(verbose=False).to("cpu").eval()
    torch.onnx.export(onnx_model, onnx_model.get_dummy_inputs(), str(out_dir / "policy.onnx"), export_params=True,
                      opset_version=18, input_names=onnx_model.input_names, output_names=onnx_model.output_names,
                      dynamo=False)
    atomic_write_json(out_dir / "policy_contract.json", contract)
    return {"torchscript": "policy.pt", "onnx": "policy.onnx", "contract": "policy_contract.json"}


def onnx_actions(path: Path, obs: np.ndarray) -> np.ndarray:
    import onnxruntime as ort

    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return sess.run(["actions"], {"obs": obs.astype(np.float32)})[0]
