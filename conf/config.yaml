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

# Every other key keeps the schema default of quadrl.config.TrainConfig: seed, device,
# torch_threads, compile, resume, progress, model.*, optim.*, collector.*, checkpoint.*,
# eval.* (docs/configuration.md: each key with its default, unit, range and source).
# The main job: 100 iterations of 32,768 frames (about 50 s on 2 cores).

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
    sweep_summary:          # summary.csv / summary.md in the sweep dir; exit status = failed jobs
      _target_: quadrl.sweeps.SweepSummary
      columns: [variant, seed, frames, final_return_mean, final_crash_fraction, wall_time_s]
