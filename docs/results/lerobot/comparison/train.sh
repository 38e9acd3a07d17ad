#!/bin/bash
# Train LeRobot's ACT or Diffusion Policy on the demo's export (issue 31's comparison), from the repository root,
# in LeRobot's environment (docs/interop.md). Usage: docs/results/lerobot/comparison/train.sh act|diffusion
set -e
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1
kind=${1:-}
case "$kind" in act|diffusion) ;; *) echo "usage: $0 act|diffusion (LEROBOT_ENV: LeRobot's environment, default ~/lerobot-env)" >&2; exit 2;; esac
out=runs/lerobot/${kind}_demo_s1
common="--dataset.repo_id=local/demo_ss_s1 --dataset.root=runs/lerobot/demo_ss_s1 --dataset.video_backend=pyav
  --policy.device=cpu --policy.push_to_hub=false --steps=3000 --batch_size=8 --log_freq=50 --save_checkpoint=true
  --save_freq=500 --output_dir=$out --wandb.enable=false --num_workers=0 --seed=0"
if [ "$kind" = act ]; then
  extra="--policy.type=act --policy.pretrained_backbone_weights=null --policy.chunk_size=20 --policy.n_action_steps=10
    --policy.dim_model=256 --policy.dim_feedforward=1024"
else
  extra="--policy.type=diffusion --policy.crop_shape=[120,120] --policy.down_dims=[128,256,512]"
fi
if [ -d "$out/checkpoints/last" ]; then
  exec nice -n 5 ${LEROBOT_ENV:-$HOME/lerobot-env}/bin/lerobot-train --config_path=$out/checkpoints/last/pretrained_model/train_config.json --resume=true
fi
exec nice -n 5 ${LEROBOT_ENV:-$HOME/lerobot-env}/bin/lerobot-train $common $extra
