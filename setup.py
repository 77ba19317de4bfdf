"""Metadata is in setup.cfg; this file adds the packages, with hyperparams/ shipped as sb3_murppo.hyperparams."""

from setuptools import find_packages, setup

CONFIG_PACKAGES = {"sb3_murppo.hyperparams": "hyperparams", "sb3_murppo.hyperparams.learned": "hyperparams/learned",
                   "sb3_murppo.hyperparams.archive": "hyperparams/archive"}

setup(
    packages=[*find_packages(include=["sb3_murppo", "sb3_murppo.*", "envs", "envs.*"]), *CONFIG_PACKAGES],
    package_dir=CONFIG_PACKAGES,
)
