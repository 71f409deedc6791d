"""Install the arm-reaching study: arm_suite (dm_control domain), agents (JAX MPO + DEP), analysis
(metrics, table, report), study (the study runner)."""

import setuptools

setuptools.setup(
    name="arm-reaching-study",
    version="0.1.0",
    description=(
        "Which RL training choices make a 2-joint 6-muscle MuJoCo arm reach like a "
        "human: dm_control domain, JAX MPO+DEP learner, metrics and study runner."
    ),
    packages=setuptools.find_packages(include=["arm_suite*", "agents*", "analysis*", "study*"]),
    package_data={"analysis": ["data/*.csv"]},
    python_requires=">=3.10",
    install_requires=[
        "dm-control>=1.0.20",
        "mujoco>=3.1",
        "dm-env",
        "jax",
        "optax",
        "dm-tree",
        "absl-py",
        "numpy",
        "scipy",
        "matplotlib",
        "imageio",
        "tqdm",
    ],
    extras_require={
        "ray": ["ray[default]>=2.9"],
        "test": ["pytest", "pytest-xdist", "ray[default]>=2.9", "ruff>=0.6"],
    },
    entry_points={
        "console_scripts": [
            "arm-train=agents.train:main",
            "arm-evaluate=analysis.evaluate:main",
            "arm-study=study.run:main",
        ],
    },
)
