"""Package layout (metadata is in pyproject.toml): every ``flatsim.*`` package found by
discovery, plus ``generated/`` (what ``make derive`` emits) installed as ``flatsim._generated``."""

from setuptools import find_packages, setup

setup(
    packages=[*find_packages(include=["flatsim", "flatsim.*"]), "flatsim._generated"],
    package_dir={"flatsim._generated": "generated"},
)
