# Local multirun in parallel processes, one per CPU core: Hydra's joblib launcher (pip install hydra-joblib-launcher,
# in the train and test extras) with n_jobs=-1 (joblib: all cores). Set hydra.launcher.n_jobs=N to use N processes.
# Pair it with threads=1 so that the parallel runs do not oversubscribe the cores.
defaults:
  - joblib

n_jobs: -1
