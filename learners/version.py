"""The version of the distribution (scoop-workbench: workbench, learners, planners), recorded in every checkpoint.

Its one home: pyproject.toml reads it (`[tool.setuptools.dynamic]`), `workbench.__version__` is it, and
`workbench --version` prints the installed copy's (tests/test_packaging.py ties them). Here, in a leaf,
because learners may not import workbench.
"""

__version__ = "0.1.0"
