# PPO-DWC-PD through TorchRL's PPOTrainer, composed from TorchRL's config nodes (trainer,
# collector, replay buffer, optimizer, logger, checkpoint) and quadrl's (env/quadrotor,
# transform/quadrl_sas, model/quadrl_actor|critic, loss/quadrl_dwc, hook/quadrl_dwc).
# ${quadrl:KEY} reads a default of quadrl's own schema (quadrl.config.TrainConfig).
# Run: python examples/ppo_trainer_dwc_pd.py [key=value ...]; resume: ... resume=RUN_DIR/checkpoints
defaults:
  - /env@training_env: transformed_env
  - /env@training_env.base_env: quadrotor
  - /transform@training_env.transform: compose
  - /transform@sas: quadrl_sas
  - /model@actor: quadrl_actor
  - /model@critic: quadrl_critic
  - /loss@loss: quadrl_dwc
  - /hook@dwc_hooks: quadrl_dwc
  - /collector@collector: sync
  - /replay_buffer@replay_buffer: tensordict
  - /storage@replay_buffer.storage: lazy_tensor
  - /sampler@replay_buffer.sampler: without_replacement
  - /optimizer@optimizer: adam
  - /logger@logger: torchrl_csv   # TorchRL's logger/csv (renamed: quadrl's conf has a csv.yaml)
  - /trainer@trainer: ppo
  - /torchrl_checkpoint@trainer.checkpoint: base   # TorchRL's checkpoint/base, renamed too
  - /checkpoint_rotation@trainer.checkpoint_rotation: base
  - _self_

seed: ${quadrl:seed}
frames_per_batch: ${quadrl:collector.frames_per_batch}
total_frames: ${quadrl:collector.total_frames}
num_minibatches: ${quadrl:algo.num_minibatches}
resume: null

training_env:
  base_env:
    seed: ${seed}
  transform:
    transforms:
      - ${sas}
      - {_target_: torchrl.envs.RewardSum}

sas:
  name: param_iii

actor:
  env: ${training_env}

critic:
  _partial_: true  # the trainer factory builds it (it reads loss_module.critic_network otherwise)

collector:
  create_env_fn: ${training_env}
  policy: ${actor}
  postproc: {_target_: quadrl.models.behaviour_log_prob_module}
  frames_per_batch: ${frames_per_batch}
  total_frames: ${total_frames}
  auto_register_policy_transforms: false

replay_buffer:
  storage:
    max_size: ${frames_per_batch}
  batch_size: ${quadrl_div:${frames_per_batch},${num_minibatches}}

optimizer:
  lr: ${quadrl:optim.lr}
  eps: ${quadrl:optim.eps}
  _partial_: true

logger:
  exp_name: ppo_dwc_pd
  log_dir: ${hydra:runtime.output_dir}

dwc_hooks:
  gamma: ${quadrl:algo.gamma}
  lmbda: ${quadrl:algo.lmbda}

trainer:
  collector: ${collector}
  total_frames: ${total_frames}
  optim_steps_per_batch: null
  loss_module: ${loss}
  actor_network: ${actor}
  critic_network: ${critic}
  optimizer: ${optimizer}
  logger: ${logger}
  replay_buffer: ${replay_buffer}
  save_trainer_file: null
  num_epochs: ${quadrl:algo.num_epochs}
  clip_norm: ${quadrl:optim.max_grad_norm}
  add_gae: false
  hooks:
    - ${dwc_hooks}
  lr_scheduler:
    _target_: torch.optim.lr_scheduler.LinearLR
    _partial_: true
    start_factor: 1.0
    end_factor: 0.0
    total_iters: ${quadrl_div:${total_frames},${frames_per_batch}}
  telemetry: minimal
  log_rewards: false
  log_interval: 0
  # TorchRL saves once more than this many frames passed since the last save
  save_trainer_interval: ${quadrl_mul:${frames_per_batch},${quadrl:checkpoint.every_iters}}
  progress_bar: true
  checkpoint_rotation:
    directory: ${hydra:runtime.output_dir}/checkpoints
    keep_last: 2

hydra:
  run:
    dir: outputs/ppo_trainer/${now:%Y-%m-%d}/${now:%H-%M-%S}_seed${seed}
  job:
    chdir: false
