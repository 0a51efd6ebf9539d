test_every: 50         # one stochastic episode on an unlearned goal (the reference's generalisation test)
rolling_window: 500    # window of the rolling success rates (the reference: 500)
sweep_every: 5000      # full sweeps over every learned and unlearned goal, both action modes (0: never)
sweep_max_goals: null  # limit the goals per split in a sweep (null: all)
