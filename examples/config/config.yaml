# examples/train_cdd.py: the paper's run by default (all curiosity, full vocabulary, 60,000 epochs).
# Every group below is a folder beside this file; `preset=<name>` applies one experiment's overrides.
defaults:
  - env: default
  - agent: default
  - loss: default
  - collector: default
  - replay: default
  - optim: default
  - logger: default
  - eval: default
  - checkpoint: default
  - preset: paper
  - _self_

# One epoch = one training episode + one update (fact sheet §0).
epochs: 60000
seed: 0
device: cpu
# Names the run folder: outputs/<experiment>/seed<seed>.
experiment: ${preset_name}
preset_name: paper

hydra:
  run:
    dir: outputs/${experiment}/seed${seed}
  sweep:
    dir: multirun/${experiment}
    subdir: seed${seed}
  job:
    chdir: false
