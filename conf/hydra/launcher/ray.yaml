# Sweeps through Ray: `python scripts/train.py -m hydra/launcher=ray seed=0,1` (needs the
# `ray` extra: pip install -e ".[ray]"). Without an address it starts a local Ray instance
# on this machine; join a running cluster with +hydra.launcher.ray.init.address=auto (or
# ray://HOST:10001). This file replaces the plugin's own `ray` node, hence the _target_.
_target_: hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher
ray:
  init:
    address: null            # null: a local Ray instance; auto / ray://host:port: a cluster
    include_dashboard: false # the dashboard needs extra packages and a port
  remote:
    num_cpus: 1              # one core per job (jobs run with one torch thread)
