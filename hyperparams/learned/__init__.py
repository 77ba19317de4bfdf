"""Learned configurations: ``hyperparams/learned/<algo>.yml``, selected with ``train.py -conf``."""
