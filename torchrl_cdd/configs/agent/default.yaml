# The agent. Default: the paper's VRNN world model, actor and critics (paper Tables S2-S7; reference_code.rst §3).
architecture: cdd      # cdd (the paper's model) | sac_gru (its SAC-GRU baseline: no world model, no curiosity)
hidden_size: null      # recurrent state size; null: the architecture's (cdd 256, sac_gru 384)
agent_voice: false     # true: add the reference's always-silent robot-voice pathway (reproduces its layer shapes)
modalities: paper     # the modality table: paper, or a name a script gave to register_modalities
