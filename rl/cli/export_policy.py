"""``uav-warp-export-policy`` / ``python tools/export_policy.py``: a trained policy as ONNX + TorchScript + contract.

    uav-warp-export-policy --checkpoint checkpoints/rpo_full_mdp.pt --out deploy/rpo_full_mdp

Writes ``policy.onnx``, ``policy.pt`` and ``contract.json`` (observation layout, frames, scales, control rate,
action-to-thrust map, recurrent state); see :mod:`rl.export`.
"""

from __future__ import annotations

from rl.cli.common import CliParser, run


def build_parser() -> CliParser:
    p = CliParser(prog="uav-warp-export-policy", description="Export a trained policy for deployment.")
    p.add_argument("--checkpoint", required=True,
                   help="small (policy_small.pt) or full (model_<it>.pt) checkpoint, or a training run's folder "
                        "(its validation pick policy_best.pt, else policy_small.pt)")
    p.add_output("--out", required=True, help="output directory")
    return p


def main(argv=None) -> dict:
    p = build_parser()
    a = p.parse_args(argv)
    from rl.export import export_policy

    try:
        paths = export_policy(a.checkpoint, a.out)  # reads the checkpoint first: a bad one fails before any work
    except ValueError as e:  # CheckpointError included
        p.error(f"--checkpoint: {e}")
    for kind, path in paths.items():
        print(f"{kind}: {path}")
    return paths


def entry() -> None:
    run(main)


if __name__ == "__main__":
    entry()
