# quadrl training config. Groups: env/, algo/, sas/, logger/; schema: quadrl.config.TrainConfig.
# `python scripts/train.py algo=ppo_dwc sas=param_iii regime=disc`; `-m` for sweeps.
defaults:
  - train_schema
  - env: default
  - sas: none
  - algo: ppo_dwc_pd      # ppo_pd / ppo_dwc_pd switch sas to param_iii; an explicit sas= wins
  - logger: wandb
  - _self_
  - regime: default       # default | paper | disc: sets batch, epochs, lr, clipping... (after _self_)
  - override hydra/job_logging: console

seed: 0
device: cpu
torch_threads: 0          # 0 = auto: 1 + idle cores (load average, re-read every iteration, at most 4); N = exactly N; null = torch default
compile: false            # torch.compile the loss forward/backward and the collection policy (CPU: slower, see docs/benchmarks.md)
resume: null              # null | auto (continue this run dir's checkpoint, else start) | PATH (checkpoint.pt or run dir)
progress: true

model:
  hidden: 64              # units per hidden layer (paper: 64)
  depth: 2                # hidden layers (paper: 2)
  per_rotor: false        # one sub-network per rotor (paper's Fig. 4)
  init: orthogonal        # orthogonal (trains) | normal (paper's N(0, 1))
  init_std: 0.5           # initial policy std, fraction of the action half-width

optim:
  lr: 3.0e-4              # paper: 2.5e-4
  max_grad_norm: 0.5      # null: no clipping (the norm is still logged)
  anneal_lr: true         # linear decay to lr_min over the run
  lr_min: 0.0
  eps: 1.0e-5

collector:
  total_frames: 3_276_800 # 100 iterations: the main job trains in about 40 s on 2 cores
  frames_per_batch: 32_768

checkpoint:
  every_iters: 8

eval:
  enabled: true           # tracking + worst-case evaluation at the end, next to PD-III
  plot: true
  convergence_every: 0    # k > 0: deterministic evaluation from fixed starts every k iterations
  convergence_starts: 64
  convergence_seed: 12345

# Run dirs name what is trained (the variant from algo.loss and sas, not the algo= preset's
# name); microseconds keep two commands started in the same second apart, and the run dir's
# lock makes any remaining collision an error rather than a mix (docs/reliability.md).
hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S-%f}_${variant:${algo.loss},${sas.name}}_seed${seed}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S-%f}
    subdir: ${hydra.job.num}_${variant:${algo.loss},${sas.name}}_seed${seed}
  output_subdir: null     # the run writes config.yaml and overrides.yaml itself, after taking its dir
  job:
    chdir: false
  callbacks:
    run_dir_probe:
      _target_: quadrl.rundir.RunDirProbe
    sweep_summary:
      _target_: quadrl.training.sweep.SweepSummary
