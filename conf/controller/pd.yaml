# The PD law of Eqs. 16-17 alone, with the gains of the sas= preset (default param_iii).
name: pd
