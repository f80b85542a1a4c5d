# quadrl evaluation config. Groups: scenario/, controller/, sas/, env/; schema:
# quadrl.evaluation.config.EvalAppConfig (struct mode: a misspelt key is an error).
#   python scripts/eval.py checkpoint=outputs/RUN scenario=robustness_size
#   python scripts/eval.py controller=pid scenario=tracking
#   python scripts/eval.py controller=pd sas=param_ii scenario=stability
#   python scripts/eval.py controller=pd scenario=tracking \
#       scenario.initial_attitude_deg=[[-30,-20,-10],[10,10,0]] scenario.arm_length=[0.31,0.8]
defaults:
  - eval_schema
  - scenario: tracking
  - controller: policy     # policy (needs checkpoint=) | pd | pid
  - sas: param_iii         # PD gains of controller=pd; a checkpoint keeps its own SAS
  - optional env: default  # the airframe; the dataclass defaults where conf/env/default.yaml is absent
  - override hydra/job_logging: console
  - _self_

# Every other key keeps the schema default of quadrl.evaluation.config.EvalAppConfig:
# checkpoint (null; a checkpoint.pt or a run dir for controller=policy), device, dtype,
# env_from_checkpoint, plot, metrics.* (docs/configuration.md).

# The dir names the scenario and what was evaluated (pd-<sas>, pid, or the checkpoint's
# variant and seed); microseconds keep two evals started in the same second apart.
hydra:
  run:
    dir: outputs/eval/${now:%Y-%m-%d}/${now:%H-%M-%S-%f}_${scenario.name}_${eval_label:${controller.name},${sas.name},${checkpoint}}
  sweep:
    dir: multirun/eval/${now:%Y-%m-%d}/${now:%H-%M-%S-%f}
    subdir: ${hydra.job.num}_${scenario.name}_${eval_label:${controller.name},${sas.name},${checkpoint}}
  output_subdir: null
  job:
    chdir: false
  callbacks:
    run_dir_probe:
      _target_: quadrl.rundir.RunDirProbe
    sweep_summary:          # summary.csv / summary.md in the sweep dir; exit status = failed jobs
      _target_: quadrl.sweeps.SweepSummary
      columns: [scenario, controller, runs, left_envelope, steady_state_mae_deg]
