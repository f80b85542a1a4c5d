# A trained policy: pass checkpoint=PATH (a checkpoint.pt or its run dir).
name: policy
