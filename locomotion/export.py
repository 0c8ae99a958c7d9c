"""`export`: a checkpoint's policy as ONNX and TorchScript, with its observation layout as metadata.

Both files map `obs` [B, d] (the `policy` group, flattened, newest history frame last) to `actions`
[B, nj]; the PD target is q* = default_joint_pos + action_scale · actions. The metadata (ONNX
metadata_props; TorchScript extra file `metadata.json`) holds the layout, joint names, default pose,
action scale and policy period, so a robot-side runner needs nothing else.
"""

from __future__ import annotations

import json
from pathlib import Path

import onnx
import torch
from tensordict import TensorDict

from locomotion.errors import UserInputError
from locomotion.policy import build_actor
from locomotion.train.checkpoint import load_checkpoint


def export_metadata(meta: dict) -> dict[str, str]:
    return {
        "task": meta["task"],
        "algo": meta["algo"],
        "obs_layout": json.dumps(json.loads(meta["obs_layout"])["policy"]),
        "obs_history": str(json.loads(meta["obs_history"])["policy"]),
        "joint_names": json.dumps(meta["joint_names"]),
        "default_joint_pos": json.dumps(meta["default_joint_pos"]),
        "action_scale": str(meta["action_scale"]),
        "policy_dt": str(meta["policy_dt"]),
    }


EXPORTED = ("policy.onnx", "policy.pt")  # the files `export` writes


def export(checkpoint_path: Path, out_dir: Path | None = None) -> tuple[Path, Path]:
    """Write `policy.onnx` and `policy.pt` into `out_dir` (default: beside the checkpoint)."""
    checkpoint = load_checkpoint(checkpoint_path)
    meta = checkpoint["meta"]
    out_dir = out_dir or checkpoint_path.parent
    for name in EXPORTED:
        if (out_dir / name).resolve() == checkpoint_path.resolve():
            raise UserInputError(
                f"export would overwrite its checkpoint {checkpoint_path}; give another --out"
            )
    out_dir.mkdir(parents=True, exist_ok=True)
    obs = _dummy_obs(meta)
    actor = build_actor(checkpoint, obs, num_actions=len(meta["joint_names"]))
    metadata = export_metadata(meta)

    onnx_path = out_dir / EXPORTED[0]
    onnx_model = actor.as_onnx(verbose=False).eval()
    torch.onnx.export(
        onnx_model,
        onnx_model.get_dummy_inputs(),
        str(onnx_path),
        input_names=["obs"],
        output_names=["actions"],
        dynamic_axes={"obs": {0: "batch"}, "actions": {0: "batch"}},
        opset_version=18,
        dynamo=False,
    )
    model = onnx.load(str(onnx_path))
    for key, value in metadata.items():
        model.metadata_props.add(key=key, value=value)
    onnx.save(model, str(onnx_path))

    jit_path = out_dir / EXPORTED[1]
    scripted = torch.jit.script(actor.as_jit().eval())
    torch.jit.save(scripted, str(jit_path), _extra_files={"metadata.json": json.dumps(metadata)})
    return onnx_path, jit_path


def _dummy_obs(meta: dict) -> TensorDict:
    """Zero observations of the checkpoint's group sizes, to build the networks without an env."""
    layout, history = json.loads(meta["obs_layout"]), json.loads(meta["obs_history"])
    sizes = {group: sum(t["size"] for t in terms) * history[group] for group, terms in layout.items()}
    return TensorDict({group: torch.zeros(1, size) for group, size in sizes.items()}, batch_size=[1])
