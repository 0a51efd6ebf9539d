"""The Hydra configs of ``python -m torchrl_cdd.train`` (a package, so that Hydra finds them in an installed wheel
whichever script calls the entry point)."""
