# python -m torchrl_cdd.train (and examples/train_cdd.py): the paper's run by default (all curiosity, full
# vocabulary, 60,000 epochs).
# Every group below is a folder beside this file; `preset=<name>` applies one experiment's overrides.
defaults:
  # the typed schema (torchrl_cdd.trainers.config.TrainConfig, registered by torchrl_cdd.train): types and keys
  - schema
  - env: default
  - agent: default
  - loss: default
  - collector: default
  - replay: default
  - optim: default
  - logger: default
  - eval: default
  - checkpoint: default
  - fidelity_flags: default
  - _self_
  # last, so that a preset's values (epochs, preset_name, ...) override this file's
  - preset: paper

# One epoch = one training episode + one update (reference_code.rst §0).
epochs: 60000
seed: 0
# reference: follow the authors' code in everything that changes what the agent sees, does or learns (every
# preset of the paper's experiments); improved: this package's corrections (docs/differences.rst). Single flags
# of the mode: the fidelity_flags group.
fidelity: reference
device: cpu
# torch intra-op threads. 1 measured fastest wherever anything else shares the cores (python -m torchrl_cdd.bench
# prints both here), suits runs in parallel, and gives numbers that do not depend on the core count (the CPU model
# still changes their last bits: docs/training.rst, "Threads and machines"); null: torch's
# default (every core), which can be faster for a single run on an idle machine.
threads: 1
# Names the run folder: outputs/<experiment>/seed<seed>.
experiment: ${preset_name}
preset_name: paper

# Multirun (-m): one folder per condition, one sub-folder per seed, e.g. multirun/exp1_all_curiosity/seed3/; every run
# resumes from its own checkpoints/last.pt when the command is run again. hydra/launcher=parallel runs them in
# parallel processes, one per core (hydra-joblib-launcher); hydra/launcher=submitit_slurm submits them to SLURM.
hydra:
  run:
    dir: outputs/${experiment}/seed${seed}
  sweep:
    dir: multirun/${experiment}
    subdir: seed${seed}
  job:
    chdir: false
    # the run folder's log file is <name>.log whichever command starts the run
    name: train_cdd
  job_logging:
    handlers:
      file:
        # the stock FileHandler, except that a run folder it cannot write is named (exit code 2)
        class: torchrl_cdd.trainers.run_folder.RunLogFileHandler
    loggers:
      # the run's own lines (folder, resume, final rates, errors), printed by the command, go to the log file only
      torchrl_cdd.run:
        handlers: [file]
        propagate: false
