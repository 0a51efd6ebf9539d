# @package _global_
# The paper's default condition: all curiosity, full vocabulary, 60,000 epochs (Experiment 1, "all curiosity").
preset_name: paper
