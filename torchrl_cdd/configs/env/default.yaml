# The arena and its task (reference_code.rst §1-§2).
vocabulary: 3          # vocabulary scale: 1 (48 goals), 2 (75) or 3 (180, the default)
verbs: null            # null: every verb of the vocabulary; or a list, e.g. [watch, be near, push forward]
exceptions: none       # none | exceptions (Experiment 3) | pseudo_exceptions (its control)
max_steps: 30          # steps per episode
num_envs: 1            # parallel training environments (1 = the paper's one episode per epoch); with more, each epoch
                       # takes one whole episode from each, every worker starting afresh (docs/training.rst)
clip_actions: false    # raise on out-of-range actions (the policy's tanh keeps them in range)
