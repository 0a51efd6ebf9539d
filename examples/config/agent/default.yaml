# The VRNN world model, actor and critics (paper Tables S2-S7; fact sheet §3).
hidden_size: 256
agent_voice: false     # true: add the reference's always-silent robot-voice pathway (reproduces its layer shapes)
