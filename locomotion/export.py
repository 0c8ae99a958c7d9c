"""`export`: a checkpoint's policy as a deployable folder.

  policy.onnx  obs [B, d] -> actions [B, nj] (the `policy` group, flattened, oldest history frame
               first; an observation normalizer is inside the graph); metadata_props hold policy.json
               under `locomotion_policy` and its `schema_version`
  policy.json  the `PolicySpec` (`locomotion/deploy.py`): robot and compiled MJCF, PD law and gains,
               timing, every observation term's definition, commands, falls, start state
  policy.pt2   the same network as a `torch.export` program, with policy.json as an extra file

`locomotion/deploy.py` runs such a folder in plain MuJoCo (`locomotion sim2sim`).
"""

from __future__ import annotations

from pathlib import Path

import onnx
import torch
from tensordict import TensorDict

from locomotion.deploy import PolicySpec, spec_json
from locomotion.errors import UserInputError
from locomotion.policy import build_actor
from locomotion.policy_spec import ONNX_FILE
from locomotion.train.checkpoint import CheckpointMeta, load_checkpoint

EXPORTED = (ONNX_FILE, "policy.json", "policy.pt2")  # the files `export` writes
METADATA_KEY = "locomotion_policy"  # the ONNX metadata entry holding policy.json


def export(checkpoint_path: Path, out_dir: Path | None = None) -> list[Path]:
    """Write policy.onnx, policy.json and policy.pt2 into `out_dir` (default: beside the checkpoint)."""
    checkpoint = load_checkpoint(checkpoint_path)
    out_dir = out_dir or checkpoint_path.parent
    paths = [out_dir / name for name in EXPORTED]
    for path in paths:
        if path.resolve() == checkpoint_path.resolve():
            raise UserInputError(
                f"export would overwrite its checkpoint {checkpoint_path}; give another --out"
            )
    meta: CheckpointMeta = checkpoint["meta"]
    spec = meta.spec
    if "file=" in spec.robot.mjcf:
        print(f"note: robot {spec.robot.name!r}'s MJCF loads files (meshes, textures); copy them beside it")
    actor = build_actor(checkpoint, _dummy_obs(meta), num_actions=len(spec.joints))
    network = actor.as_onnx(verbose=False).eval()  # a plain module: obs [B, d] -> actions [B, nj]
    text = spec_json(spec)
    out_dir.mkdir(parents=True, exist_ok=True)
    _write_onnx(network, spec, text, paths[0])
    paths[1].write_text(text, encoding="utf-8")
    example = torch.zeros(2, spec.observations.size)  # a batch of 2: torch.export specializes 1
    program = torch.export.export(network, (example,), dynamic_shapes=({0: torch.export.Dim("batch")},))
    torch.export.save(program, paths[2], extra_files={"policy.json": text})
    return paths


def _write_onnx(network: torch.nn.Module, spec: PolicySpec, text: str, path: Path) -> None:
    torch.onnx.export(
        network,
        (torch.zeros(1, spec.observations.size),),
        str(path),
        input_names=["obs"],
        output_names=["actions"],
        dynamic_axes={"obs": {0: "batch"}, "actions": {0: "batch"}},
        opset_version=18,
        dynamo=False,
    )
    model = onnx.load(str(path))
    model.metadata_props.add(key=METADATA_KEY, value=text)
    model.metadata_props.add(key="schema_version", value=str(spec.schema_version))
    onnx.save(model, str(path))


def _dummy_obs(meta: CheckpointMeta) -> TensorDict:
    """Zero observations of the checkpoint's group sizes, to build the networks without an env."""
    return TensorDict({group: torch.zeros(1, size) for group, size in meta.obs_sizes.items()}, batch_size=[1])
