"""Package discovery that pyproject.toml alone cannot express (metadata lives there).

Every ``wnchl*`` package is found automatically; the top-level ``codegen/`` and
``c_runtime/`` directories ship inside the package as ``wnchl.codegen`` and
``wnchl.c_runtime`` (their templates and C files are package data).
"""

from setuptools import find_packages, setup

setup(
    packages=find_packages(include=["wnchl", "wnchl.*"]) + ["wnchl.codegen", "wnchl.c_runtime"],
    package_dir={"wnchl.codegen": "codegen", "wnchl.c_runtime": "c_runtime"},
)
